"""Writing a tracked take: C3D (read back by livedance's corpus reader) or CSV positions, and
the per-marker, per-frame visibility and residual report.

* C3D: markers in mm in the lab's Z-up frame (livedance's C3D writer converts from Y up; a
  calibration whose world has Z up comes out unchanged), at the video frame rate; frames where
  a marker is lost are written as gaps (all-zero samples, the C3D convention the reader fills).
* positions CSV (wide): ``frame, time_s, <marker>_x, <marker>_y, <marker>_z, ...`` in metres in
  the calibration's world frame, empty cells where lost.
* report CSV (long): ``frame, time_s, marker, state, n_views, views, residual_px, x_m, y_m,
  z_m, flagged`` with ``state`` tracked / predicted / lost, ``views`` the cameras used, e.g.
  ``0 2 3``, and ``flagged`` 1 where the views placed the marker but the segment-length check
  set it aside (it broke its distances to its body-segment neighbours; its state is then
  predicted or lost).

A marker map file (JSON ``{"label name": "C3D name", ...}``) renames the markers in the outputs,
e.g. to the joint-marker names of :mod:`livedance.capture.markers`.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from livedance.capture.calib import Calibration
from livedance.capture.tracker import STATE_NAMES, TrackResult
from livedance.data.c3d import write_c3d
from livedance.errors import LivedanceError, atomic_output, atomic_write_bytes, check_readable_file


def read_marker_map(path: str | os.PathLike) -> dict[str, str]:
    """Read a marker map: a JSON object ``{label name: output name}``."""
    p = check_readable_file(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise LivedanceError(f"{p}: not valid JSON ({exc})") from exc
    if not isinstance(doc, dict) or not all(isinstance(k, str) and isinstance(v, str) and v
                                            for k, v in doc.items()):
        raise LivedanceError(f"{p}: expected an object mapping label names to C3D names")
    out = list(doc.values())
    dup = sorted({v for v in out if out.count(v) > 1})
    if dup:
        raise LivedanceError(f"{p}: output name(s) {', '.join(dup)} given twice")
    return dict(doc)


def output_names(names: list[str], mapping: dict[str, str] | None, where: str = "") -> list[str]:
    """The output name of each marker (unmapped markers keep their label name)."""
    if not mapping:
        return list(names)
    unknown = [k for k in mapping if k not in names]
    if unknown:
        raise LivedanceError(f"{where or 'marker map'}: marker(s) {', '.join(unknown)} are not "
                             f"in the labels ({', '.join(names)})")
    out = [mapping.get(n, n) for n in names]
    if len(set(out)) != len(out):
        raise LivedanceError(f"{where or 'marker map'}: two markers get the same output name")
    return out


def write_take_c3d(path: str | os.PathLike, result: TrackResult, calibration: Calibration,
                   names: list[str] | None = None) -> Path:
    """Write the positions as C3D (atomically; lost frames as gaps)."""
    p = Path(path)
    yup = result.xyz @ calibration.to_yup.T
    with atomic_output(p) as tmp:
        write_c3d(tmp, names or result.names, yup, result.fps)
    return p


def positions_csv(result: TrackResult, names: list[str] | None = None) -> str:
    """The take's positions as wide CSV text (see the module docstring); ``names`` replace
    the tracker's marker names in the header."""
    names = names or result.names
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["frame", "time_s"] + [f"{n}_{a}" for n in names for a in "xyz"])
    for k in range(result.n_frames):
        row = [k, f"{k / result.fps:.4f}"]
        for m in range(len(names)):
            x = result.xyz[k, m]
            row += ["" if not np.isfinite(c) else f"{c:.5f}" for c in x]
        w.writerow(row)
    return buf.getvalue()


def report_csv(result: TrackResult, names: list[str] | None = None) -> str:
    """The per-marker, per-frame report as long CSV text (see the module docstring)."""
    names = names or result.names
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["frame", "time_s", "marker", "state", "n_views", "views", "residual_px",
                "x_m", "y_m", "z_m", "flagged"])
    for k in range(result.n_frames):
        t = f"{k / result.fps:.4f}"
        for m, n in enumerate(names):
            x = result.xyz[k, m]
            r = result.residual_px[k, m]
            views = " ".join(str(v) for v in np.nonzero(result.used[k, m])[0])
            w.writerow([k, t, n, STATE_NAMES[int(result.state[k, m])], int(result.n_views[k, m]),
                        views, "" if not np.isfinite(r) else f"{r:.3f}"]
                       + ["" if not np.isfinite(c) else f"{c:.5f}" for c in x]
                       + [int(result.flagged[k, m])])
    return buf.getvalue()


def write_positions_csv(path: str | os.PathLike, result: TrackResult,
                        names: list[str] | None = None) -> Path:
    """Write :func:`positions_csv` to ``path`` atomically; returns the path."""
    p = Path(path)
    atomic_write_bytes(p, positions_csv(result, names).encode())
    return p


def write_report_csv(path: str | os.PathLike, result: TrackResult,
                     names: list[str] | None = None) -> Path:
    """Write :func:`report_csv` to ``path`` atomically; returns the path."""
    p = Path(path)
    atomic_write_bytes(p, report_csv(result, names).encode())
    return p


def read_report_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a report CSV back: ``{"state": (T, M) int8, "n_views": (T, M), "residual_px":
    (T, M), "xyz": (T, M, 3), "flagged": (T, M) bool, "names": [...]}`` (for scripts and the
    tests; a report without the ``flagged`` column reads as none flagged)."""
    p = check_readable_file(path)
    rows = list(csv.DictReader(p.read_text().splitlines()))
    names = list(dict.fromkeys(r["marker"] for r in rows))
    T = max(int(r["frame"]) for r in rows) + 1
    inv = {v: k for k, v in STATE_NAMES.items()}
    state = np.zeros((T, len(names)), np.int8)
    nv = np.zeros((T, len(names)), int)
    res = np.full((T, len(names)), np.nan)
    xyz = np.full((T, len(names), 3), np.nan)
    flagged = np.zeros((T, len(names)), bool)
    for r in rows:
        k, m = int(r["frame"]), names.index(r["marker"])
        state[k, m] = inv[r["state"]]
        nv[k, m] = int(r["n_views"])
        if r["residual_px"]:
            res[k, m] = float(r["residual_px"])
        if r["x_m"]:
            xyz[k, m] = [float(r["x_m"]), float(r["y_m"]), float(r["z_m"])]
        flagged[k, m] = r.get("flagged") == "1"
    return {"names": names, "state": state, "n_views": nv, "residual_px": res, "xyz": xyz,
            "flagged": flagged}


def summary_table(result: TrackResult, names: list[str] | None = None) -> str:
    """The per-marker summary as an aligned text table."""
    names = names or result.names
    rows = result.summary()
    w = max(6, *(len(n) for n in names))
    lines = [f"{'marker':<{w}}  tracked  predicted   lost  longest gap  views  residual"
             "  flagged"]
    for n, r in zip(names, rows):
        res = "-" if r["median_residual_px"] is None else f"{r['median_residual_px']:.2f} px"
        lines.append(f"{n:<{w}}  {r['tracked_pct']:6.1f}%  {r['predicted_pct']:8.1f}%  "
                     f"{r['lost_pct']:5.1f}%  {r['longest_gap_s']:9.2f} s  {r['mean_views']:5.2f}"
                     f"  {res:>8}  {r['flagged']:7d}")
    return "\n".join(lines)
