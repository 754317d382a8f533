"""airpath: open mean-value diesel air-path plant, LPV identification and rate-based MPC.

The library knows nothing of Snakemake; the workflow's rule scripts call it.
"""

__version__ = "0.1.0"
