"""BVH export and import.

Files written here follow the conventions Blender's and MotionBuilder's BVH importers expect:
Y up, the character facing +Z, root channels ``Xposition Yposition Zposition`` then three
rotations, every other joint three rotation channels in its Euler order (BVH order ``Zrotation
Xrotation Yrotation`` means ``R = Rz Rx Ry``), angles in degrees, ``Frame Time`` = 1 / fps.
Lengths are written in metres by default (Blender imports them 1:1 at its default scale
1.0); pass ``units="cm"`` for MotionBuilder, which assumes centimetres.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass

import numpy as np

from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file
from livedance.motion.rotations import check_order
from livedance.motion.skeleton import Skeleton

#: Length units of BVH files and their scale from metres.
UNITS = {"m": 1.0, "cm": 100.0, "mm": 1000.0}


@dataclass
class BVHMotion:
    """A read BVH: ``skeleton`` (metres), pose frames ``angles (n, n_dof)`` (m, rad), ``fps``."""

    skeleton: Skeleton
    angles: np.ndarray
    fps: float


def _fmt(x: float) -> str:
    s = f"{x:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def bvh_text(sk: Skeleton, angles: np.ndarray, fps: float, units: str = "m") -> str:
    """The BVH text of pose frames ``(n, n_dof)`` on skeleton ``sk``."""
    if units not in UNITS:
        raise ValueError(f"units must be one of {', '.join(UNITS)}")
    a = np.atleast_2d(np.asarray(angles, float))
    if a.shape[1] != sk.n_dof:
        raise ValueError(f"expected {sk.n_dof} values per frame, got {a.shape[1]}")
    if not np.all(np.isfinite(a)):
        raise ValueError("pose frames contain NaN or inf")
    if fps <= 0:
        raise ValueError("fps must be positive")
    scale = UNITS[units]
    out = io.StringIO()
    out.write("HIERARCHY\n")

    def write(j: int, depth: int) -> None:
        ind = "\t" * depth
        off = " ".join(_fmt(v * scale) for v in sk.offsets[j])
        if not sk.orders[j]:
            out.write(f"{ind}End Site\n{ind}{{\n{ind}\tOFFSET {off}\n{ind}}}\n")
            return
        kind = "ROOT" if j == 0 else "JOINT"
        out.write(f"{ind}{kind} {sk.names[j]}\n{ind}{{\n{ind}\tOFFSET {off}\n")
        rots = " ".join(f"{c}rotation" for c in sk.orders[j])
        if j == 0:
            out.write(f"{ind}\tCHANNELS 6 Xposition Yposition Zposition {rots}\n")
        else:
            out.write(f"{ind}\tCHANNELS 3 {rots}\n")
        kids = sk.children(j)
        if not kids:
            out.write(f"{ind}\tEnd Site\n{ind}\t{{\n{ind}\t\tOFFSET 0 0 0\n{ind}\t}}\n")
        for c in kids:
            write(c, depth + 1)
        out.write(f"{ind}}}\n")

    write(0, 0)
    out.write(f"MOTION\nFrames: {len(a)}\nFrame Time: {1.0 / fps:.8f}\n")
    vals = a.copy()
    vals[:, :3] *= scale
    vals[:, 3:] = np.degrees(vals[:, 3:])
    np.savetxt(out, vals, fmt="%.6f", delimiter=" ")
    return out.getvalue()


def write_bvh(path: str | os.PathLike, sk: Skeleton, angles: np.ndarray, fps: float,
              units: str = "m") -> None:
    """Write a BVH file atomically (never a half-written file)."""
    atomic_write_bytes(path, bvh_text(sk, angles, fps, units).encode("ascii"))


def read_bvh(path: str | os.PathLike, units: str = "m", like: Skeleton | None = None
             ) -> BVHMotion:
    """Read a BVH file written in ``units`` (lengths come back in metres, angles in rad).

    End sites are named ``<parent>_End``; with ``like`` (a skeleton of the same hierarchy, e.g.
    the one the file was written from) its joint names are used instead.

    Supported: a root with 3 position and 3 rotation channels (any order) and joints with 3
    rotation channels; anything else is a :class:`LivedanceError` naming the file and line.
    """
    p = check_readable_file(path)
    if units not in UNITS:
        raise ValueError(f"units must be one of {', '.join(UNITS)}")
    scale = 1.0 / UNITS[units]
    try:
        text = p.read_text(encoding="ascii", errors="strict")
    except UnicodeDecodeError as exc:
        raise LivedanceError(f"{p}: not a BVH text file") from exc
    lines = text.splitlines()
    toks: list[tuple[int, list[str]]] = [(i + 1, ln.split()) for i, ln in enumerate(lines)
                                         if ln.strip()]
    pos = 0

    def err(msg: str, ln: int | None = None) -> LivedanceError:
        where = f" line {ln}" if ln else ""
        return LivedanceError(f"{p}:{where} {msg}")

    if not toks or toks[0][1][0].upper() != "HIERARCHY":
        raise err("not a BVH file (no HIERARCHY header)", toks[0][0] if toks else None)
    pos = 1
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    orders: list[str] = []
    chans: list[list[str]] = []
    stack: list[int] = []
    pending = None  # joint index waiting for its '{'
    while pos < len(toks):
        ln, t = toks[pos]
        key = t[0].upper()
        if key == "MOTION":
            break
        if key in ("ROOT", "JOINT") or (key == "END" and len(t) > 1 and t[1].upper() == "SITE"):
            if key == "ROOT" and names:
                raise err("more than one ROOT (not supported)", ln)
            if key != "ROOT" and not stack:
                raise err(f"{t[0]} outside of a joint", ln)
            if key == "END":
                nm = f"{names[stack[-1]]}_End"
            else:
                if len(t) < 2:
                    raise err(f"{key} without a name", ln)
                nm = " ".join(t[1:])
            names.append(nm)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            orders.append("")
            chans.append([])
            pending = len(names) - 1
        elif key == "{":
            if pending is None:
                raise err("unexpected '{'", ln)
            stack.append(pending)
            pending = None
        elif key == "}":
            if not stack:
                raise err("unbalanced '}'", ln)
            stack.pop()
        elif key == "OFFSET":
            if not stack or len(t) != 4:
                raise err("OFFSET needs 3 numbers inside a joint", ln)
            try:
                offsets[stack[-1]] = [float(v) * scale for v in t[1:]]
            except ValueError as exc:
                raise err("OFFSET values are not numbers", ln) from exc
        elif key == "CHANNELS":
            if not stack:
                raise err("CHANNELS outside of a joint", ln)
            j = stack[-1]
            try:
                k = int(t[1])
            except (IndexError, ValueError) as exc:
                raise err("CHANNELS needs a count", ln) from exc
            cs = t[2:]
            if len(cs) != k:
                raise err(f"CHANNELS says {k} but lists {len(cs)}", ln)
            rot = [c[0].upper() for c in cs if c.lower().endswith("rotation")]
            posc = [c[0].upper() for c in cs if c.lower().endswith("position")]
            if len(rot) + len(posc) != k:
                raise err(f"unknown channel in {' '.join(cs)}", ln)
            if len(rot) != 3 or len(set(rot)) != 3:
                raise err(f"joint {names[j]} needs 3 distinct rotation channels", ln)
            if j == 0 and sorted(posc) != ["X", "Y", "Z"]:
                raise err("the root needs Xposition Yposition Zposition", ln)
            if j != 0 and posc:
                raise err(f"joint {names[j]} has position channels (not supported)", ln)
            orders[j] = check_order("".join(rot))
            chans[j] = [c[0].upper() + ("p" if c.lower().endswith("position") else "r")
                        for c in cs]
        else:
            raise err(f"unexpected '{t[0]}' in HIERARCHY", ln)
        pos += 1
    if stack or pending is not None:
        raise err("HIERARCHY ends inside a joint (missing '}')")
    if not names:
        raise err("no joints in HIERARCHY")
    if pos >= len(toks):
        raise err("no MOTION section")
    if not orders[0]:
        raise err("root has no channels")
    # --- motion --------------------------------------------------------------------------
    try:
        ln, t = toks[pos + 1]
        if t[0].lower() != "frames:":
            raise err("expected 'Frames:'", ln)
        n_frames = int(t[1])
        ln, t = toks[pos + 2]
        if " ".join(t[:2]).lower() != "frame time:":
            raise err("expected 'Frame Time:'", ln)
        frame_time = float(t[2])
    except (IndexError, ValueError) as exc:
        raise err("malformed MOTION header") from exc
    if frame_time <= 0 or n_frames < 0:
        raise err("frame count or frame time not positive")
    rows = toks[pos + 3:]
    n_ch = sum(len(c) for c in chans)
    if len(rows) < n_frames:
        raise err(f"truncated: {len(rows)} of {n_frames} frames")
    bad = next((ln for ln, r in rows[:n_frames] if len(r) != n_ch), None)
    if bad is not None:
        raise err(f"motion rows must have {n_ch} values", bad)
    try:
        data = np.array([[float(v) for v in r] for _, r in rows[:n_frames]], float)
    except ValueError as exc:
        raise err("non-numeric motion data") from exc
    data = data.reshape(n_frames, n_ch)
    if not np.all(np.isfinite(data)):
        raise err("motion data contains NaN or inf")
    if like is not None and list(like.parents) == parents and list(like.orders) == orders:
        names = list(like.names)
    sk = Skeleton(names, np.array(parents), np.array(offsets), orders, name=p.stem)
    angles = np.zeros((n_frames, sk.n_dof))
    col = 0
    k_rot = {int(j): k for k, j in enumerate(sk.rot_joints)}
    for j, cs in enumerate(chans):
        for c in cs:
            axis, kind = c[0], c[1]
            if kind == "p":
                angles[:, "XYZ".index(axis)] = data[:, col] * scale
            else:
                k = k_rot[j]
                angles[:, 3 + 3 * k + orders[j].index(axis)] = np.radians(data[:, col])
            col += 1
    return BVHMotion(sk, angles, 1.0 / frame_time)
