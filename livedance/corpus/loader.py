"""``load_corpus``: one entry point for the ChoreoNet corpus and for manifest-described ones."""

from __future__ import annotations

import os
from pathlib import Path

from livedance.corpus.choreonet import load_choreonet
from livedance.corpus.manifest import load_manifest
from livedance.data.corpus import Corpus
from livedance.errors import LivedanceError


def find_manifest(root: Path) -> Path | None:
    if root.is_file():
        return root
    for name in ("corpus.json", "corpus.toml", "livedance-corpus.json", "livedance-corpus.toml"):
        if (root / name).is_file():
            return root / name
    return None


def load_corpus(root: str | os.PathLike, progress: bool = True, use_cache: bool = True,
                cache_path: str | os.PathLike | None = None) -> Corpus:
    """Load a corpus: a ChoreoNet directory (with ``choreography/``), a manifest file (JSON or
    TOML, see :mod:`livedance.data.manifest`) or a directory holding ``corpus.json`` /
    ``corpus.toml``.  ``progress`` shows a tqdm bar while captures are solved."""
    r = Path(root)
    if not r.exists():
        raise LivedanceError(f"{r}: no such file or directory")
    if r.is_dir() and (r / "choreography").is_dir():
        return load_choreonet(r, progress=progress, use_cache=use_cache, cache_path=cache_path)
    m = find_manifest(r)
    if m is None:
        raise LivedanceError(f"{r}: not a corpus (no choreography/ folder and no corpus.json or "
                             f"corpus.toml manifest)")
    return load_manifest(m, progress=progress, use_cache=use_cache, cache_path=cache_path)
