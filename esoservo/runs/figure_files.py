"""How our figures are written: the formats (`--format`), the PNG resolution, atomic files.
Imports no plotting library (the command line reads FORMATS before it needs one)."""
from __future__ import annotations

from pathlib import Path

FORMATS = ("png", "svg", "pdf")
PNG_DPI = 200        # 1500 px across a 7.5 in figure: fit for a paper


def save_figure(fig, targets, **savefig) -> list[Path]:
    """Write `fig` to each target path, in the format its suffix names (PNG at PNG_DPI), each
    atomically (esoservo.base.files.atomic_file: never a half-written figure); closes it."""
    import matplotlib.pyplot as plt
    from esoservo.base.files import atomic_file
    paths = [Path(t) for t in targets]
    try:
        for path in paths:
            fmt = path.suffix[1:].lower()
            with atomic_file(path, "wb") as f:
                fig.savefig(f, format=fmt if fmt in FORMATS else "png", dpi=PNG_DPI, **savefig)
    finally:
        plt.close(fig)
    return paths
