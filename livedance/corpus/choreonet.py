"""The whole ChoreoNet corpus: its performances and its figure takes, solved from the capture.

The music side (choreography, beats, alignment) is read by :mod:`livedance.data.choreonet`; this
module adds the figure takes of ``movement_interval.csv``, each capture solved to the livedance
skeleton once (cached, :mod:`livedance.corpus.solve`).
"""

from __future__ import annotations

import os
import warnings

import numpy as np
from tqdm import tqdm

from livedance.corpus.solve import solve_capture
from livedance.data.choreonet import (
    MOVE_RE,
    ChoreoNetWarning,
    Interval,
    load_performances,
    parse_movement,
    read_intervals,
)
from livedance.data.corpus import Corpus, FigureTake
from livedance.errors import check_readable_dir
from livedance.motion.mocap import average_skeleton


def load_choreonet(root: str | os.PathLike, progress: bool = True, use_cache: bool = True,
                   cache_path: str | os.PathLike | None = None):
    """The whole ChoreoNet corpus: performances (:func:`load_performances`) and figure takes.

    Takes come from ``movement_interval.csv``: each referenced ``raw_c3d/<file>.c3d`` is solved
    once (cached), and each row's frame range becomes a :class:`FigureTake` of label
    ``<style>-<figure>``.  Rows whose capture is absent (the waltz), rows that are not figures
    (``NIL``), rows without a beat count and rows outside their capture are skipped with a
    :class:`ChoreoNetWarning` summarising them.  The canonical skeleton is the left/right
    symmetric mean of the subjects' skeletons.
    """
    r = check_readable_dir(root)
    perfs = load_performances(r)
    notes: list[str] = []
    takes: dict[str, list[FigureTake]] = {}
    subjects: dict = {}
    csv_path = r / "movement_interval.csv"
    rows = read_intervals(csv_path) if csv_path.is_file() else []
    if not csv_path.is_file():
        notes.append(f"{csv_path}: absent, no figure takes")
    by_file: dict[str, list[Interval]] = {}
    skipped: dict[str, list[str]] = {}
    for row in rows:
        if not MOVE_RE.match(row.take):
            skipped.setdefault("not a figure", []).append(row.take)
            continue
        if row.n_beats is None or row.n_beats <= 0:
            skipped.setdefault("no beat count", []).append(row.take)
            continue
        by_file.setdefault(row.c3d, []).append(row)
    files = sorted(by_file)
    absent = [f for f in files if not (r / "raw_c3d" / f"{f}.c3d").is_file()]
    for f in absent:
        skipped.setdefault(f"capture {f}.c3d absent", []).extend(x.take for x in by_file[f])
    present = [f for f in files if f not in absent]
    for f in tqdm(present, desc="solving capture", unit="file", disable=not progress):
        path = r / "raw_c3d" / f"{f}.c3d"
        solved = solve_capture(path, use_cache=use_cache, cache_path=cache_path)
        subjects[f] = solved.skeleton
        notes.extend(solved.notes)
        n = len(solved.angles)
        for row in by_file[f]:
            if row.start >= n:
                skipped.setdefault(f"outside {f}.c3d", []).append(row.take)
                continue
            end = min(row.end, n)
            if end < row.end:
                notes.append(f"{row.take}: frames {row.start}-{row.end} clipped to {n} frames "
                             f"of {f}.c3d")
            label, _ = parse_movement(row.take.split("-")[0], row.take)
            err = solved.error[row.start:end]
            takes.setdefault(label, []).append(FigureTake(
                label=label, take=row.take, angles=solved.angles[row.start:end].copy(),
                fps=solved.fps, n_beats=int(row.n_beats), source=path,
                frames=(row.start, end), subject=f,
                fk_rms=float(np.sqrt(np.mean(err ** 2)))))
    for why, names in skipped.items():
        notes.append(f"skipped {len(names)} take row(s), {why}: " + ", ".join(names[:8])
                     + (" ..." if len(names) > 8 else ""))
        warnings.warn(f"ChoreoNet: skipped {len(names)} take row(s) of {csv_path.name} ({why})",
                      ChoreoNetWarning, stacklevel=2)
    canon = average_skeleton(list(subjects.values()))
    for lab in takes:
        takes[lab].sort(key=lambda t: t.take)
    return Corpus(performances=perfs, takes=takes, skeleton=canon, root=r,
                  subjects=subjects, notes=notes)
