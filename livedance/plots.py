"""Plots on matplotlib's non-interactive Agg backend, written atomically as PNG.

matplotlib is imported only when a plot is made (it is an optional, heavy part of a run:
~0.3 s to import), so :func:`pyplot` imports it inside the function.
"""

from __future__ import annotations

import os

from livedance.errors import atomic_output


def pyplot():
    """:mod:`matplotlib.pyplot` on the Agg backend (no display needed)."""
    import matplotlib  # heavy and only needed for plots: imported on first use

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike) -> None:
    """Lay out ``fig``, write it as PNG to ``path`` atomically (never a half-written file) and
    close it."""
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    pyplot().close(fig)
