"""The kit's two files: a blind manifest for the server and a key for the report.

``manifest.json`` is all the server (and so the browser) knows: the trial ids, the two clip
files of each trial (random names under ``clips/``) and the sibling pairs of trials (the same
two clips in both orders).  Nothing in it says which condition a clip shows or which side is
which.  ``key.json`` holds the table, the segments and which cell side every clip is; only
``livedance abtest report`` reads it.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from livedance.abtest.conditions import Table
from livedance.abtest.layout import Layout, tokens
from livedance.errors import LivedanceError, atomic_write_bytes

FORMAT = "livedance-abtest"
VERSION = 1
MANIFEST = "manifest.json"
KEY = "key.json"
ANSWERS = "answers.jsonl"
CLIPS = "clips"
#: What a clip file is called: random hex, nothing else.
CLIP_NAME = re.compile(r"^[0-9a-f]{16}\.mp4$")


def clip_names(layout: Layout) -> dict[tuple[int, str], str]:
    """``(segment index, "a"|"b") → clip file name``: random names, seeded by the layout's
    seed but not derivable from the condition."""
    rng = np.random.default_rng([layout.seed, 0xC11B])
    names = tokens(rng, 2 * len(layout.segments), 16)
    return {(s.index, side): names[2 * i + k] + ".mp4"
            for i, s in enumerate(layout.segments) for k, side in enumerate("ab")}


def manifest_document(layout: Layout, clips: dict[tuple[int, str], str], title: str) -> dict:
    """The blind manifest (see the module docstring)."""
    trials = {}
    for t in sorted(layout.trials, key=lambda t: t.id):
        trials[t.id] = {"left": clips[(t.segment, t.left)], "right": clips[(t.segment, t.right)]}
    return {"format": FORMAT, "version": VERSION, "title": title, "seed": layout.seed,
            "seconds": layout.seconds, "trials": trials,
            "pairs": [list(p) for p in sorted(layout.pairs)]}


def key_document(layout: Layout, table: Table, clips: dict[tuple[int, str], str],
                 songs: dict[str, dict]) -> dict:
    """The key: table, layout, which clip shows what, and how each song was read."""
    segs = []
    for s in layout.segments:
        cell = table.cells[s.cell]
        segs.append({"index": s.index, "song": s.song, "start_s": round(s.start, 4),
                     "end_s": round(s.end, 4), "cell": s.cell,
                     "a": {"condition": cell.a, "variant": 0, "clip": clips[(s.index, "a")]},
                     "b": {"condition": cell.b, "variant": 1 if cell.diagonal else 0,
                           "clip": clips[(s.index, "b")]}})
    return {"format": FORMAT + "-key", "version": VERSION, "table": table.to_dict(),
            "layout": layout.to_dict(), "segments": segs, "songs": songs}


def write_json(path: Path, doc: dict) -> None:
    atomic_write_bytes(path, (json.dumps(doc, indent=1) + "\n").encode())


def _read(path: Path, what: str) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LivedanceError(f"{path}: no such file (is {path.parent} a kit made by "
                             f"'livedance abtest make'?)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LivedanceError(f"{path}: not a readable {what} ({exc})") from None
    if not isinstance(doc, dict):
        raise LivedanceError(f"{path}: not a {what}")
    return doc


def read_manifest(kit: str | os.PathLike) -> dict:
    """The kit's manifest, checked: trials with two clip names each that exist under
    ``clips/``, and sibling pairs covering every trial once."""
    p = Path(kit) / MANIFEST
    doc = _read(p, "kit manifest")
    try:
        if doc["format"] != FORMAT or doc["version"] != VERSION:
            raise ValueError(f"format {doc.get('format')} version {doc.get('version')}")
        trials, pairs = doc["trials"], doc["pairs"]
        if not isinstance(trials, dict) or not trials:
            raise ValueError("no trials")
        for tid, t in trials.items():
            if set(t) != {"left", "right"}:
                raise ValueError(f"trial {tid} must name left and right clips")
            for c in (t["left"], t["right"]):
                if not isinstance(c, str) or not CLIP_NAME.match(c):
                    raise ValueError(f"trial {tid}: bad clip name {c!r}")
                if not (Path(kit) / CLIPS / c).is_file():
                    raise ValueError(f"clip {CLIPS}/{c} of trial {tid} is missing")
        flat = [t for pr in pairs for t in pr]
        if any(len(pr) != 2 for pr in pairs) or sorted(flat) != sorted(trials):
            raise ValueError("pairs must hold every trial exactly once, two by two")
        int(doc["seed"])
    except (KeyError, TypeError, ValueError) as exc:
        raise LivedanceError(f"{p}: inconsistent kit manifest ({exc})") from None
    return doc


def read_key(kit: str | os.PathLike) -> dict:
    """The kit's key (the report's view): table, segments, and ``trial id → (segment,
    left side)``."""
    p = Path(kit) / KEY
    doc = _read(p, "kit key")
    try:
        if doc["format"] != FORMAT + "-key" or doc["version"] != VERSION:
            raise ValueError(f"format {doc.get('format')} version {doc.get('version')}")
        doc["table_obj"] = Table.from_dict(doc["table"])
        doc["layout_obj"] = Layout.from_dict(doc["layout"])
    except (KeyError, TypeError, ValueError) as exc:
        raise LivedanceError(f"{p}: inconsistent kit key ({exc})") from None
    return doc
