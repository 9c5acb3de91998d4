"""Helpers shared by the sub-commands: output paths, plotting backend, progress."""

from __future__ import annotations

import os
from pathlib import Path

from livedance.errors import check_output_path


def output_path(path: str | os.PathLike, force: bool) -> Path:
    """Validate an output file name (refuses to overwrite without ``--force``)."""
    return check_output_path(path, force=force)


def fresh_path(stem: str, suffix: str, directory: str | os.PathLike = ".") -> Path:
    """``stem.suffix`` in ``directory``, or ``stem-1.suffix``, ``stem-2.suffix``… if taken."""
    d = Path(directory)
    p = d / f"{stem}{suffix}"
    i = 1
    while p.exists():
        p = d / f"{stem}-{i}{suffix}"
        i += 1
    return p


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> None:
    """Lay out, write atomically as PNG (never a half-written file) and close a figure."""
    from livedance.errors import atomic_output

    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)
