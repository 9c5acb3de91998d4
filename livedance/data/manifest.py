"""Describe your own dance corpus in a small manifest and load it with ``load_corpus``.

A manifest is a JSON (``corpus.json``) or TOML (``corpus.toml``) file; relative paths are taken
from the manifest's folder.  Example (JSON)::

    {
      "livedance_corpus": 1,
      "name": "salsa-lab",
      "performances": [
        {
          "id": "song1",
          "style": "salsa",
          "audio": "music/song1.wav",
          "beats": "beats/song1.beats",
          "start_time": 2.1,
          "figures": [
            {"label": "salsa-basic", "beats": 8, "take": "basic-1"},
            {"label": "HOLD", "beats": 2},
            {"label": "salsa-turn", "beats": 8}
          ]
        }
      ],
      "takes": [
        {"label": "salsa-basic", "take": "basic-1", "file": "mocap/basic.bvh", "beats": 8},
        {"label": "salsa-turn", "take": "turn-1", "file": "mocap/session.c3d",
         "frames": [1200, 1680], "beats": 8}
      ]
    }

Performances: ``id``, ``style``, ``audio`` (optional), ``beats`` — a ``.beats`` file
(``time_s<TAB>beat_in_bar``) or an inline list of times in s — optional ``meter`` (default: the
largest beat_in_bar, else 4), and ``figures`` in time order, each ``label``, ``beats`` (length
in beats) and optional ``take``.  Figures are contiguous from ``start_beat`` (an index into the
beats) or from the beat nearest ``start_time`` (s); default the first beat.  ``HOLD`` means stay
still until the next figure.

Takes: ``label``, optional ``take`` name, ``file`` — a BVH file (``units`` ``"m"`` default or
``"cm"``) or a C3D capture with the 41-marker Plug-in-Gait set (solved to the livedance
skeleton; ``"markers": "joints"`` for the 17-marker joint set of ``livedance capture``, see
:mod:`livedance.corpus.joints`) — optional ``frames`` ``[start, end)`` and ``beats`` (the
figure's length in beats).
All BVH takes must share one hierarchy, and C3D takes cannot be mixed with BVH takes of another
hierarchy; the corpus skeleton is that hierarchy (for C3D, the mean of the subjects).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from livedance.data.beatfile import read_beats
from livedance.data.corpus import FigureSpan, Performance
from livedance.errors import LivedanceError, check_readable_file

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10: JSON manifests only
    tomllib = None

MANIFEST_VERSION = 1


def read_manifest(path: str | os.PathLike) -> dict:
    """Parse and validate the manifest's structure (not the files it names)."""
    p = check_readable_file(path)
    try:
        text = p.read_text(encoding="utf-8")
        if p.suffix.lower() == ".toml":
            if tomllib is None:
                raise LivedanceError(f"{p}: TOML manifests need Python 3.11+ (use JSON)")
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except (UnicodeDecodeError, ValueError) as exc:  # JSON and TOML decode errors
        kind = "TOML" if p.suffix.lower() == ".toml" else "JSON"
        raise LivedanceError(f"{p}: not valid {kind} ({exc})") from exc
    if not isinstance(data, dict):
        raise LivedanceError(f"{p}: expected an object at the top level")
    v = data.get("livedance_corpus")
    if v != MANIFEST_VERSION:
        raise LivedanceError(f"{p}: 'livedance_corpus' must be {MANIFEST_VERSION} (got {v!r})")
    perfs = data.get("performances", [])
    takes = data.get("takes", [])
    if not isinstance(perfs, list) or not isinstance(takes, list):
        raise LivedanceError(f"{p}: 'performances' and 'takes' must be lists")
    if not perfs and not takes:
        raise LivedanceError(f"{p}: no performances and no takes")
    for k, q in enumerate(perfs):
        where = f"{p}: performances[{k}]"
        if not isinstance(q, dict):
            raise LivedanceError(f"{where}: expected an object")
        for key in ("id", "style", "beats", "figures"):
            if key not in q:
                raise LivedanceError(f"{where}: missing '{key}'")
        if not isinstance(q["figures"], list) or not q["figures"]:
            raise LivedanceError(f"{where}: 'figures' must be a non-empty list")
        for i, f in enumerate(q["figures"]):
            if not isinstance(f, dict) or "label" not in f or "beats" not in f:
                raise LivedanceError(f"{where}.figures[{i}]: needs 'label' and 'beats'")
            if not isinstance(f["beats"], int) or f["beats"] <= 0:
                raise LivedanceError(f"{where}.figures[{i}]: 'beats' must be a positive integer")
    for k, t in enumerate(takes):
        where = f"{p}: takes[{k}]"
        if not isinstance(t, dict) or "label" not in t or "file" not in t:
            raise LivedanceError(f"{where}: needs 'label' and 'file'")
        fr = t.get("frames")
        if fr is not None and (not isinstance(fr, list) or len(fr) != 2
                               or not all(isinstance(x, int) for x in fr) or fr[0] < 0
                               or fr[1] <= fr[0]):
            raise LivedanceError(f"{where}: 'frames' must be [start, end) with 0 <= start < end")
        b = t.get("beats", 0)
        if not isinstance(b, int) or b < 0:
            raise LivedanceError(f"{where}: 'beats' must be a non-negative integer")
        if t.get("markers", "plug-in-gait") not in ("plug-in-gait", "joints"):
            raise LivedanceError(f"{where}: 'markers' must be \"plug-in-gait\" or \"joints\"")
    return data


def read_performance(q: dict, base: Path, where: str) -> Performance:
    """One ``performances`` entry ``q`` of a checked manifest (paths from ``base``; ``where``
    names it in errors) → :class:`Performance`."""
    b = q["beats"]
    if isinstance(b, str):
        t, bib = read_beats(base / b)
    elif isinstance(b, list) and b and all(isinstance(x, (int, float)) for x in b):
        t = np.asarray(b, float)
        if np.any(np.diff(t) <= 0):
            raise LivedanceError(f"{where}: beat times must increase")
        bib = np.zeros(len(t), int)
    else:
        raise LivedanceError(f"{where}: 'beats' must be a .beats file or a list of times")
    meter = int(q.get("meter") or (bib.max() if bib.max() > 0 else 4))
    if "start_beat" in q:
        i0 = int(q["start_beat"])
    elif "start_time" in q:
        i0 = int(np.argmin(np.abs(t - float(q["start_time"]))))
    else:
        i0 = 0
    figs, s = [], i0
    for f in q["figures"]:
        figs.append(FigureSpan(str(f["label"]), s, int(f["beats"]), f.get("take")))
        s += int(f["beats"])
    if s >= len(t) + 1 or i0 < 0:
        raise LivedanceError(f"{where}: the figures need beats {i0}..{s} but there are "
                             f"{len(t)} beats")
    audio = base / q["audio"] if q.get("audio") else None
    if audio is not None and not audio.is_file():
        raise LivedanceError(f"{where}: audio file {audio} not found")
    fit = {"start_beat": i0, "n_beats": s - i0, "tracked_beats": len(t), "ok": True,
           "problems": [], "notes": []}
    return Performance(str(q["id"]), str(q["style"]), audio, t, bib, figs, meter, fit)
