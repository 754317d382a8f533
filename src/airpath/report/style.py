"""One figure style for the whole study: print-resolution PNG plus PDF, units on every axis."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

DPI = 300

RC = {
    "figure.dpi": 100, "savefig.dpi": DPI, "font.size": 9, "axes.titlesize": 9,
    "axes.labelsize": 9, "legend.fontsize": 8, "xtick.labelsize": 8, "ytick.labelsize": 8,
    "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.2,
    "figure.constrained_layout.use": True,
}


def figure(nrows: int = 1, ncols: int = 1, width_in: float = 7.0, height_in: float = 4.0, **kw):
    with plt.rc_context(RC):
        return plt.subplots(nrows, ncols, figsize=(width_in, height_in), squeeze=False, **kw)


def save(fig, png_path: str | Path) -> None:
    """Write ``png_path`` and a PDF next to it, atomically enough for a DAG (temp + rename)."""
    import os

    png = Path(png_path)
    png.parent.mkdir(parents=True, exist_ok=True)
    with plt.rc_context(RC):
        for path in (png, png.with_suffix(".pdf")):
            tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
            fig.savefig(tmp, dpi=DPI)
            os.replace(tmp, path)
    plt.close(fig)
