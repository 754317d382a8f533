# Environment for every rule when run with `snakemake --sdm conda`: the package and its pinned
# dependencies, installed from the repository (paths relative to this file).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r ../../requirements.txt
      - -e ../..
