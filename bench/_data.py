"""Shared by the learning benchmarks: the ChoreoNet pieces as model-ready songs."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def choreonet_songs(data_dir: str | Path, music_only: bool = False) -> list | None:
    """``prepare_songs`` of ``data_dir/choreonet``'s pieces, or ``None`` (with a note) if absent;
    ``music_only``: also the pieces whose choreography does not fit (style training only, as
    ``livedance train``/``evaluate`` use them)."""
    from livedance.data.choreonet import load_performances
    from livedance.learn.model import prepare_songs

    root = Path(data_dir) / "choreonet"
    if not root.is_dir():
        print(f"skip: {root} not found")
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        perfs = load_performances(root, music_only=music_only)
    return prepare_songs(perfs, n_jobs=2)
