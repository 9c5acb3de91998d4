"""Marker capture from C3D files (via ezc3d), validated and gap-repaired.

Markers come back in **metres** in livedance's world axes (**Y up**; the C3D's Z-up lab frame
``(x, y, z)`` becomes ``(x, z, -y)``), labels without the subject prefix (``"vskvsk2:LFHD"`` →
``"LFHD"``).  Missing samples (NaN, or the all-zero / negative-residual convention of C3D) are
filled by linear interpolation along time, with a warning that says which markers and how many
frames were repaired; a marker that is missing throughout is dropped with a warning; isolated
single-frame spikes (labelling glitches) are replaced by the neighbours' midpoint, with a
warning.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError, check_readable_file

#: The 41-marker Plug-in-Gait full-body set.
PLUG_IN_GAIT = (
    "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC "
    "LSHO LUPA LELB LFRM LWRA LWRB LFIN RSHO RUPA RELB RFRM RWRA RWRB RFIN "
    "LFWT RFWT LBWT RBWT "
    "LTHI LKNE LSHN LANK LHEE LTOE LMT5 RTHI RKNE RSHN RANK RHEE RTOE RMT5"
).split()

#: Lab Z-up → livedance Y-up: (x, y, z) → (x, z, -y).
ZUP_TO_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 1e-1}


class MocapWarning(UserWarning):
    """Marker data was repaired (gaps filled, markers dropped or synthesised)."""


@dataclass
class MarkerData:
    """Marker trajectories: ``xyz`` ``(n_frames, n_markers, 3)`` m (Y up), ``fps`` Hz."""

    labels: list[str]
    xyz: np.ndarray
    fps: float
    source: Path | None = None
    subject: str = ""
    repaired: dict | None = None

    @property
    def n_frames(self) -> int:
        return int(self.xyz.shape[0])

    def __contains__(self, label: str) -> bool:
        return label in self.labels

    def get(self, label: str) -> np.ndarray:
        """``(n_frames, 3)`` trajectory of one marker."""
        return self.xyz[:, self.labels.index(label)]


def fill_gaps(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Linearly interpolate ``x (n, ...)`` over time where ``valid (n,)`` is False; the ends are
    held at the nearest valid sample.  Vectorised over trailing axes."""
    n = len(x)
    idx = np.nonzero(valid)[0]
    if len(idx) == n or len(idx) == 0:
        return x
    t = np.arange(n)
    flat = x.reshape(n, -1)
    out = np.empty_like(flat)
    for k in range(flat.shape[1]):
        out[:, k] = np.interp(t, idx, flat[idx, k])
    return out.reshape(x.shape)


def repair_markers(labels: list[str], xyz: np.ndarray, where: str = "",
                   invalid: np.ndarray | None = None) -> tuple[list[str], np.ndarray, dict]:
    """Fill gaps of each marker (NaN/inf or flagged ``invalid (n, m)``), drop markers missing
    throughout.  Returns the kept labels, the repaired array and ``{label: n_frames_filled}``
    (``-1`` for a dropped marker); warns with :class:`MocapWarning` when anything was done."""
    bad = ~np.all(np.isfinite(xyz), axis=-1)
    if invalid is not None:
        bad |= invalid
    n = xyz.shape[0]
    report: dict = {}
    keep = []
    out = xyz.copy()
    for m, lab in enumerate(labels):
        nb = int(bad[:, m].sum())
        if nb == n:
            report[lab] = -1
            continue
        keep.append(m)
        if nb:
            out[:, m] = fill_gaps(np.where(bad[:, m, None], 0.0, xyz[:, m]), ~bad[:, m])
            report[lab] = nb
    if report:
        filled = [f"{k} ({v} frames)" for k, v in report.items() if v > 0]
        dropped = [k for k, v in report.items() if v < 0]
        msg = []
        if filled:
            msg.append("filled gaps by linear interpolation in " + ", ".join(filled))
        if dropped:
            msg.append("dropped markers with no data: " + ", ".join(dropped))
        warnings.warn(f"{where}: " + "; ".join(msg), MocapWarning, stacklevel=3)
    return [labels[m] for m in keep], out[:, keep], report


def remove_spikes(labels: list[str], xyz: np.ndarray, where: str = "",
                  threshold: float = 0.04) -> tuple[np.ndarray, int]:
    """Replace single-frame spikes (a sample more than ``threshold`` m off the midpoint of its
    neighbours, which themselves agree) by that midpoint; warns with what was repaired."""
    if len(xyz) < 3:
        return xyz, 0
    mid = 0.5 * (xyz[2:] + xyz[:-2])
    dev = np.linalg.norm(xyz[1:-1] - mid, axis=-1)
    span = np.linalg.norm(xyz[2:] - xyz[:-2], axis=-1)
    spike = (dev > threshold) & (span < 0.5 * dev)
    n = int(spike.sum())
    if n:
        out = xyz.copy()
        out[1:-1][spike] = mid[spike]
        which = sorted({labels[i] for i in np.nonzero(spike)[1]})
        warnings.warn(f"{where}: removed {n} single-frame marker spike(s) in {', '.join(which)}",
                      MocapWarning, stacklevel=3)
        return out, n
    return xyz, 0


def _expected_size(p: Path) -> tuple[int, int] | None:
    """``(expected bytes, frames)`` from the C3D header (Intel byte order), or ``None`` when
    the header cannot say (other byte orders, 16-bit frame counter overflow)."""
    import struct

    with open(p, "rb") as fh:
        h = fh.read(512)
    if len(h) < 512 or h[1] != 0x50:
        return None
    n_pts, n_analog, first, last = struct.unpack_from("<HHHH", h, 2)
    scale = struct.unpack_from("<f", h, 12)[0]
    start_block = struct.unpack_from("<H", h, 16)[0]
    if last == 0xFFFF or start_block == 0 or not np.isfinite(scale) or last < first:
        return None
    word = 4 if scale < 0 else 2
    frames = last - first + 1
    per_frame = n_pts * 4 * word + n_analog * word
    return (start_block - 1) * 512 + frames * per_frame, frames


def read_c3d(path: str | os.PathLike, required: tuple[str, ...] | list[str] = (),
             max_gap_fraction: float = 0.5) -> MarkerData:
    """Read marker trajectories from a C3D file.

    ``required``: labels that must be present (after removing the subject prefix); a missing
    one is a :class:`LivedanceError` naming the file and the markers.  A marker with more than
    ``max_gap_fraction`` of its frames missing is an error too (too little data to repair).
    A file whose data block is shorter than its header says is reported as truncated.
    """
    p = check_readable_file(path)
    try:
        import ezc3d
    except ImportError as exc:  # pragma: no cover - dependency declared in pyproject
        raise LivedanceError("reading C3D needs the 'ezc3d' package (pip install ezc3d)") from exc
    exp = _expected_size(p)
    if exp is not None and p.stat().st_size < exp[0]:
        raise LivedanceError(f"{p}: truncated C3D file ({p.stat().st_size} of {exp[0]} bytes "
                             f"for {exp[1]} frames)")
    try:
        c = ezc3d.c3d(str(p))
    except (OSError, RuntimeError, ValueError) as exc:
        raise LivedanceError(f"{p}: not a readable C3D file ({exc})") from exc
    try:
        params = c["parameters"]["POINT"]
        raw_labels = [str(x) for x in params["LABELS"]["value"]]
        rate = float(np.ravel(params["RATE"]["value"])[0])
        units = str(params.get("UNITS", {}).get("value", ["mm"])[0]).strip().lower() or "mm"
        pts = np.asarray(c["data"]["points"], float)          # (4, n_markers, n_frames)
        header = c["header"]["points"]
        residuals = c["data"].get("meta_points", {}).get("residuals")
    except (KeyError, IndexError, TypeError) as exc:
        raise LivedanceError(f"{p}: C3D file lacks the POINT parameters ({exc})") from exc
    if pts.ndim != 3 or pts.shape[1] == 0 or pts.shape[2] == 0:
        raise LivedanceError(f"{p}: C3D file holds no marker data")
    n_expected = int(header["last_frame"]) - int(header["first_frame"]) + 1
    if pts.shape[2] < n_expected:
        raise LivedanceError(f"{p}: truncated C3D file ({pts.shape[2]} of {n_expected} frames)")
    if not np.isfinite(rate) or rate <= 0:
        raise LivedanceError(f"{p}: invalid point rate {rate}")
    if units not in _UNIT_SCALE:
        raise LivedanceError(f"{p}: unknown point units {units!r}")
    if len(raw_labels) < pts.shape[1]:
        raw_labels += [f"M{i}" for i in range(len(raw_labels), pts.shape[1])]
    raw_labels = raw_labels[: pts.shape[1]]
    subject = raw_labels[0].split(":")[0] if ":" in raw_labels[0] else ""
    labels = [lab.split(":")[-1].strip() for lab in raw_labels]
    xyz = np.transpose(pts[:3], (2, 1, 0)) * _UNIT_SCALE[units]      # (n, m, 3)
    invalid = np.all(xyz == 0.0, axis=-1)
    if residuals is not None:
        r = np.asarray(residuals, float)
        if r.ndim == 3 and r.shape[1:] == (pts.shape[1], pts.shape[2]):
            invalid |= (r[0] < 0).T
    # de-duplicate labels (keep the first)
    seen, keep = set(), []
    for i, lab in enumerate(labels):
        if lab not in seen:
            seen.add(lab)
            keep.append(i)
    labels = [labels[i] for i in keep]
    xyz, invalid = xyz[:, keep], invalid[:, keep]
    missing = [m for m in required if m not in labels]
    if missing:
        raise LivedanceError(f"{p}: missing required marker(s) {', '.join(missing)}")
    bad = invalid | ~np.all(np.isfinite(xyz), axis=-1)
    frac = bad.mean(axis=0)
    too = [labels[i] for i in np.nonzero((frac > max_gap_fraction) & (frac < 1.0))[0]
           if labels[i] in required]
    if too:
        raise LivedanceError(f"{p}: marker(s) {', '.join(too)} missing in more than "
                             f"{max_gap_fraction:.0%} of frames")
    labels, xyz, report = repair_markers(labels, xyz, where=str(p), invalid=invalid)
    dropped_required = [m for m in required if m not in labels]
    if dropped_required:
        raise LivedanceError(f"{p}: required marker(s) {', '.join(dropped_required)} hold no data")
    xyz, n_spikes = remove_spikes(labels, xyz, where=str(p))
    if n_spikes:
        report["spikes"] = n_spikes
    xyz = xyz @ ZUP_TO_YUP.T
    return MarkerData(labels, np.ascontiguousarray(xyz), rate, p, subject, report or None)


def write_c3d(path: str | os.PathLike, labels: list[str], xyz_m: np.ndarray, fps: float) -> None:
    """Write markers ``(n, m, 3)`` in m, Y up, to a C3D file in mm, Z up (for tests/exports)."""
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(fps)]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    zup = (np.asarray(xyz_m, float) @ ZUP_TO_YUP) * 1000.0           # inverse of the read map
    n, m, _ = zup.shape
    pts = np.ones((4, m, n))
    pts[:3] = np.transpose(np.nan_to_num(zup, nan=0.0), (2, 1, 0))
    c["data"]["points"] = pts
    c.write(str(path))
