"""Inputs the fault tests make for themselves: a tune in every format, cut copies, bad files,
tampered models, a small manifest corpus with music, BVH and C3D takes, and a multicamera
marker take (``livedance capture``)."""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import soundfile as sf
from _capture_scene import (
    COLOURS,
    board_view,
    labels_for,
    look_at_camera,
    render,
    ring_rig,
    rotation,
    trajectories,
)
from _synth import synth_angles, synth_markers, synth_skeleton

from livedance.audio.synth import make_tune
from livedance.capture.calib import write_calibration
from livedance.capture.labels import write_labels
from livedance.data.c3d import write_c3d
from livedance.learn.modelfile import archive_checksum, read_archive
from livedance.motion.bvh import write_bvh
from livedance.motion.skeleton import canonical_skeleton

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "models" / "default.ldm"
FORMATS = {"wav": ("WAV", "PCM_16"), "flac": ("FLAC", "PCM_16"), "ogg": ("OGG", "VORBIS"),
           "mp3": ("MP3", "MPEG_LAYER_III")}


def env(**kw) -> dict:
    """The environment of a livedance subprocess run from this tree."""
    e = dict(os.environ, PYTHONPATH=str(ROOT), LIVEDANCE_DEBUG="0",
             PYGAME_HIDE_SUPPORT_PROMPT="1", SDL_VIDEODRIVER="dummy")
    e.pop("LIVEDANCE_STRICT", None)
    e.update({k: str(v) for k, v in kw.items()})
    return e


def cli(*args, timeout: float = 600, cwd=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "livedance", *map(str, args)], cwd=cwd,
                          env=env(**kw), capture_output=True, text=True, timeout=timeout)


def messages(err: str) -> list[str]:
    """livedance's own lines on stderr (progress bars, rewritten with \\r, are not lines)."""
    return [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("livedance")]


def snapshot(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (hidden ones too) with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and not p.is_symlink()}


def leftovers(d: Path) -> list[str]:
    """Temporary or partial files a run left in ``d``."""
    return sorted(p.name for p in d.rglob(".*") if ".tmp-" in p.name or ".rec-" in p.name)


def dead_pid() -> int:
    """The id of a process that has just ended (for a stale partial file)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def cut(src: Path, dst: Path, fraction: float = 0.6) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


def _take(sk, n_beats, fps=80.0, tempo=110.0, phase=0.0, amp=0.3):
    n = int(n_beats * 60.0 / tempo * fps)
    ph = np.arange(n) / (n - 1) * n_beats
    a = np.zeros((n, sk.n_dof))
    a[:, 1] = sk.hip_height()
    rot = list(sk.rot_joints)
    for name, k in (("LeftLeg", 0), ("RightLeg", 0), ("LeftForeArm", 2)):
        c = 3 + 3 * rot.index(sk.index(name)) + k
        a[:, c] = amp * (1 - np.cos(2 * np.pi * ph + phase))
    return a


def make_corpus(root: Path, n_songs: int = 4, bars: int = 8) -> Path:
    """A manifest corpus: ``n_songs`` tunes of two styles with beats and figures, two BVH takes
    and one C3D take (solved through the capture cache)."""
    for d in ("music", "beats", "mocap"):
        (root / d).mkdir(parents=True, exist_ok=True)
    sk = canonical_skeleton()
    write_bvh(root / "mocap" / "a.bvh", sk, _take(sk, 4), 80.0)
    write_bvh(root / "mocap" / "b.bvh", sk, _take(sk, 4, phase=np.pi, amp=0.5), 80.0)
    ssk = synth_skeleton()
    labels, xyz = synth_markers(ssk, synth_angles(ssk, n=240))
    write_c3d(root / "mocap" / "session.c3d", labels, xyz, 80.0)
    perfs = []
    kinds = [("X", 100, 4), ("Y", 150, 3), ("X", 104, 4), ("Y", 146, 3)]
    for i in range(n_songs):
        style, bpm, meter = kinds[i % 4]
        tune = make_tune(bpm=bpm, meter=meter, bars=bars, sr=22050, seed=i)
        sf.write(root / "music" / f"s{i}.wav", tune.y, tune.sr)
        (root / "beats" / f"s{i}.beats").write_text("".join(
            f"{t:.3f}\t{b}\n" for t, b in zip(tune.beats, tune.beat_in_bar)))
        nb = 4 if style == "X" else 6
        labs = [f"{style}-a", f"{style}-b"] if style == "X" else [f"{style}-c", f"{style}-d"]
        figs = [{"label": labs[k % 2], "beats": nb} for k in range(meter * bars // nb)]
        perfs.append({"id": f"s{i}", "style": style, "audio": f"music/s{i}.wav",
                      "beats": f"beats/s{i}.beats", "start_beat": 0, "figures": figs})
    man = {"livedance_corpus": 1, "performances": perfs, "takes": [
        {"label": "X-a", "take": "a-1", "file": "mocap/a.bvh", "beats": 4},
        {"label": "X-b", "take": "b-1", "file": "mocap/b.bvh", "beats": 4},
        {"label": "X-c", "take": "c-1", "file": "mocap/session.c3d", "frames": [40, 200],
         "beats": 4}]}
    (root / "corpus.json").write_text(json.dumps(man))
    return root


def _write_mp4v(path: Path, frames, fps: float) -> Path:
    """BGR frames as MPEG-4 part 2 with OpenCV's writer (ten times faster than H.264 here)."""
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for f in frames:
        out.write(f)
    out.release()
    return path


def make_capture_take(root: Path, n_frames: int = 8) -> Path:
    """Three 320x240 views of three coloured markers (``cam0.mp4`` ..), their calibration
    ``cams.yaml`` and first-frame labels ``labels.json``, in ``root`` (240 frames: 1 s)."""
    root.mkdir(parents=True, exist_ok=True)
    calib = ring_rig(3)
    X = trajectories(n_frames, 3, seed=4)
    cols = [COLOURS["red"], COLOURS["green"], COLOURS["blue"]]
    frames = [render(calib, X[k], cols) for k in range(n_frames)]
    for v in range(3):
        _write_mp4v(root / f"cam{v}.mp4", [f[v] for f in frames], 30.0)
    write_calibration(root / "cams.yaml", calib)
    write_labels(root / "labels.json", labels_for(calib, X[0], ["a", "b", "c"]))
    return root


def make_board_videos(root: Path, n_frames: int = 60) -> list[Path]:
    """Three synchronised 640x480 videos of a checkerboard (8x5 inner corners, 55 mm squares)
    lying still on the floor, seen by all three cameras (``board0.mp4`` ..)."""
    root.mkdir(parents=True, exist_ok=True)
    flat = rotation([1, 0, 0], np.pi)
    t = -flat @ np.array([8 * 0.055 / 2, 5 * 0.055 / 2, 0.0])
    paths = []
    for i in range(3):
        a = 2 * np.pi * i / 3 + 0.4
        cam = look_at_camera(f"cam{i}", (1.5 * np.cos(a), 1.5 * np.sin(a), 1.1), (0, 0, 0.15),
                             (640, 480), 520.0)
        img = board_view(cam, flat, t, 8, 5, 0.055)
        paths.append(_write_mp4v(root / f"board{i}.mp4", [img] * n_frames, 10.0))
    return paths


def edited_model(src: Path, dst: Path, edit, checksum: bool = True) -> Path:
    """A copy of a model file with its metadata edited by ``edit(meta)``; with ``checksum``
    the checksum is recomputed (only the field checks can then refuse it)."""
    arrays, meta = read_archive(src)
    edit(meta)
    if checksum:
        meta["checksum"] = archive_checksum(arrays, meta)
    buf = io.BytesIO()
    blob = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    np.savez_compressed(buf, __meta__=blob, **arrays)
    dst.write_bytes(buf.getvalue())
    return dst


def build(d: Path) -> SimpleNamespace:
    """Every input of the fault tests, made in ``d`` (about 3 s)."""
    t0 = time.time()
    k = SimpleNamespace(dir=d)
    tune = make_tune(bpm=120, meter=4, bars=8, sr=22050, seed=3)
    k.song = d / "song.wav"
    sf.write(k.song, tune.y, tune.sr)
    k.seconds = len(tune.y) / tune.sr
    k.full, k.cut = {}, {}
    for ext, (fmt, sub) in FORMATS.items():
        k.full[ext] = d / f"full.{ext}"
        sf.write(k.full[ext], tune.y, tune.sr, format=fmt, subtype=sub)
        k.cut[ext] = cut(k.full[ext], d / f"cut.{ext}")
    k.text = d / "text.mp3"
    k.text.write_text("this is not audio\n" * 40)
    k.empty = d / "empty.wav"
    k.empty.write_bytes(b"")
    k.unsupported = d / "song.xyz"
    k.unsupported.write_bytes(b"\1" * 256)
    k.bad_model = edited_model(DEFAULT_MODEL, d / "meters.ldm",
                               lambda m: m["meters"].__setitem__("C", 0))
    k.tampered_model = edited_model(DEFAULT_MODEL, d / "tampered.ldm",
                                    lambda m: m["meters"].__setitem__("C", 3), checksum=False)
    k.corpus = make_corpus(d / "corpus")
    k.capture = make_capture_take(d / "capture")
    k.cache = d / "cache"
    k.build_seconds = time.time() - t0
    return k


def copy_into(k: SimpleNamespace, d: Path, *names: str) -> dict[str, Path]:
    """Copies of kit files (attribute names, ``cut.wav``-style for the dicts) into ``d``."""
    out = {}
    for n in names:
        if "." in n:
            a, ext = n.split(".")
            src = getattr(k, a)[ext]
        else:
            src = getattr(k, n)
        dst = d / src.name
        if src.is_dir():
            shutil.copytree(src, dst)
        else:
            shutil.copy(src, dst)
        out[n] = dst
    return out
