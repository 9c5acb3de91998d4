"""Outputs of every command, written to a folder, and two such folders compared byte for byte.

    python bench/golden.py write DIR [--corpus ../shared/data/choreonet] [--quick]
    python bench/golden.py compare DIR_A DIR_B

A change that must not change behaviour (a redesign, a speed-up) is checked by writing the
outputs before and after it and comparing them.  What is written:

* ``live-set``: the frames of the live engine on a set (a cha-cha, 3 s of silence, a rumba)
  fed block by block as ``livedance live SONG SONG`` feeds it (2048-sample blocks, 4 s
  read-ahead, the worker thread), every field of every frame the sinks receive, and the bytes
  of each frame's OSC and VMC bundles (beat and figure events included);
* ``live-room``: the same at read-ahead 0 (a room) with 512-sample blocks on 90 s of a tango;
* ``play``: the frames ``livedance play`` sends for 30 s of a song (OSC and VMC bytes);
* the files and standard output of ``beats`` (offline and ``--online``), ``features``
  (MFCC, CSCC), ``classify``, ``choreograph`` (every scenario), ``render`` (``--bvh`` and
  ``--json``; the MP4's decoded frames), ``corpus info --json``, ``corpus export-bvh``,
  ``train`` (the model file) and ``demo``.

``compare`` lists each file as ``same`` or ``DIFFERS`` (for arrays, the largest difference)
and exits 1 if any differs.  Lines of standard output that report a duration in seconds of
wall time are left out of the comparison (they differ from run to run).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: stdout lines with wall-clock durations, which differ between two runs of the same code
_TIMING = re.compile(r"\b(in \d+(\.\d+)? s\b|ms late|s/iter|it/s)")


def _frame_arrays(frames, osc, vmc) -> dict:
    """Every field of ``frames`` (sink frames) as arrays, and their OSC/VMC bundle digests."""
    out: dict[str, list] = {k: [] for k in (
        "index", "time_s", "angles", "positions", "rotations", "local", "label", "beat",
        "beat_in_bar", "bar_phase", "meter", "bpm", "beat_time", "style")}
    h_osc, h_vmc = [], []
    for f in frames:
        for k in out:
            out[k].append(getattr(f, k))
        h_osc.append(hashlib.sha256(osc.pack(f)).hexdigest()[:16])
        h_vmc.append(hashlib.sha256(vmc.pack(f)).hexdigest()[:16])
    arr = {k: np.asarray(v) for k, v in out.items()}
    arr["osc_sha"] = np.asarray(h_osc)
    arr["vmc_sha"] = np.asarray(h_vmc)
    return arr


def _sinks(skeleton):
    from livedance.sinks.osc import OscSink
    from livedance.sinks.vmc import VmcSink

    osc = OscSink("127.0.0.1", 9, skeleton=skeleton)
    vmc = VmcSink("127.0.0.1", 9, skeleton=skeleton)
    osc.open()
    vmc.open()
    return osc, vmc


def _engine_frames(model, paths, block, read_ahead, pause, duration=None):
    """The sink frames the engine gives for ``paths`` played as live, pulled as the player
    pulls them (``EngineSource``)."""
    from livedance.audio.live import ReplayAsLive
    from livedance.live.engine import SR, LiveEngine

    try:  # where the engine's frame source lives (it moved in the live redesign)
        from livedance.live.source import EngineSource
    except ImportError:  # pragma: no cover - depends on the checkout
        from livedance.live.player import EngineSource  # type: ignore
    eng = LiveEngine(model, fps=60.0, read_ahead=read_ahead, threaded=True)
    src = ReplayAsLive(paths, SR, block, realtime=False, pause=pause)
    source = EngineSource(eng, src.blocks(duration=duration), keep=10 ** 7)
    frames, i = [], 0
    try:
        while True:
            frames.append(source.frame(i))
            i += 1
    except Exception as exc:  # StopPlayback at the end of the audio
        if type(exc).__name__ != "StopPlayback":
            raise
    finally:
        eng.close()
    figs = [(s.label, s.start_beat, s.n_beats) for s in eng.state.figures]
    return frames, {"beats": np.asarray(eng.beats), "figures": np.asarray(figs, dtype=object)
                    .astype(str), "switches": np.asarray(eng.state.switches, dtype=object)
                    .astype(str), "sections": np.asarray(
                        [(s.start, s.quiet_from, s.end, s.style) for s in eng.sections],
                        dtype=object).astype(str)}


def _save_frames(path: Path, frames, extra, skeleton) -> None:
    osc, vmc = _sinks(skeleton)
    arr = _frame_arrays(frames, osc, vmc)
    arr.update(extra)
    np.savez(path, **arr)


def _run(out: Path, name: str, argv: list[str], files: list[str] = ()) -> None:
    """Run ``livedance ARGV`` in ``out``; keep its stdout as ``name.stdout``."""
    env = dict(os.environ, LIVEDANCE_CACHE=str(out / ".cache"), PYTHONHASHSEED="0",
               OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "livedance", *argv], cwd=out, env=env,
                       capture_output=True, text=True)
    (out / f"{name}.stdout").write_text(r.stdout + f"[exit {r.returncode}]\n")
    if r.returncode != 0:
        print(f"  {name}: exit {r.returncode}: {r.stderr.strip().splitlines()[-1:]}")
    else:
        print(f"  {name}: ok")


def write(out: Path, corpus: Path, quick: bool, only: set[str] | None = None) -> int:
    from livedance.learn.modelfile import default_model_path, load_model

    out.mkdir(parents=True, exist_ok=True)
    music = corpus / "music"
    if not music.is_dir():
        print(f"skip: {music} not found")
        return 0
    model = load_model(default_model_path())
    sk = model.skeleton()
    c1, r1, r2, t2 = (str(music / p) for p in ("C/1.mp3", "R/1.mp3", "R/2.mp3", "T/2.mp3"))
    def want(name: str) -> bool:
        return only is None or name in only

    if want("live-set"):
        print("live engine on a set (cha-cha, pause, rumba)")
        dur = 150.0 if quick else None
        frames, extra = _engine_frames(model, [c1, r1], 2048, 4.0, 3.0,
                                       duration=None if dur is None else 2 * dur)
        _save_frames(out / "live-set.npz", frames, extra, sk)
        print(f"  {len(frames)} frames")
    if want("live-room"):
        print("live engine as in a room (read-ahead 0, 512-sample blocks)")
        frames, extra = _engine_frames(model, [t2], 512, 0.0, 0.0, duration=90.0)
        _save_frames(out / "live-room.npz", frames, extra, sk)
        print(f"  {len(frames)} frames")
    if only is not None and not only - {"live-set", "live-room"}:
        return 0

    print("play: the offline dance's frames")
    from livedance.cli import build_parser
    from livedance.cli.render import song_dance
    try:
        from livedance.sinks.player import MotionSource
    except ImportError:  # pragma: no cover
        from livedance.frames import MotionSource  # type: ignore
    args = build_parser().parse_args(["play", r2, "--start", "20", "--duration", "30"])
    song, _, motion = song_dance(args, model)
    src = MotionSource.from_song(motion, song, model)
    _save_frames(out / "play.npz", list(src), {}, sk)

    print("commands")
    _run(out, "beats", ["beats", c1, "-o", "c1.beats"])
    _run(out, "beats-online", ["beats", c1, "--online", "-o", "c1-online.beats"])
    _run(out, "features-mfcc", ["features", r2, "--kind", "mfcc", "-o", "r2-mfcc.npy"])
    _run(out, "features-cscc", ["features", r2, "--kind", "cscc", "-o", "r2-cscc.npy"])
    _run(out, "classify", ["classify", t2])
    for sc in ("best", "likely", "exchangeable", "acoustic", "transition"):
        _run(out, f"choreograph-{sc}", ["choreograph", r2, "--scenario", sc, "--seed", "3",
                                        "-o", f"r2-{sc}.json"])
    _run(out, "render", ["render", c1, "--start", "30", "--duration", "6", "--size", "320x180",
                         "-o", "c1.mp4", "--bvh", "c1.bvh", "--json", "c1.json"])
    _run(out, "render-thesis", ["render", t2, "--start", "10", "--duration", "6", "--method",
                                "thesis", "--size", "320x180", "-o", "t2.mp4", "--bvh",
                                "t2.bvh"])
    _run(out, "corpus-info", ["corpus", "info", str(corpus), "--json"])
    _run(out, "export-bvh", ["corpus", "export-bvh", str(corpus), "C-3-1", "-o", "c3.bvh"])
    _run(out, "demo", ["demo", "-o", "demo.mp4", "--seconds", "4"])
    if not quick:
        _run(out, "train", ["train", str(corpus), "-o", "trained.ldm"])
    for mp4 in sorted(out.glob("*.mp4")):
        _decode_digest(mp4)
    return 0


def _decode_digest(mp4: Path) -> None:
    """``NAME.mp4.frames``: a digest of each decoded video frame and of the audio."""
    import av

    lines = []
    with av.open(str(mp4)) as c:
        for fr in c.decode(video=0):
            lines.append(hashlib.sha256(fr.to_ndarray(format="rgb24").tobytes()).hexdigest())
    with av.open(str(mp4)) as c:
        h = hashlib.sha256()
        for fr in c.decode(audio=0):
            h.update(fr.to_ndarray().tobytes())
        lines.append("audio " + h.hexdigest())
    mp4.with_suffix(".mp4.frames").write_text("\n".join(lines) + "\n")


def _same(a: Path, b: Path) -> tuple[bool, str]:
    if a.suffix == ".npz" or a.suffix == ".npy":
        A = np.load(a, allow_pickle=False)
        B = np.load(b, allow_pickle=False)
        if a.suffix == ".npy":
            A, B = {"": A}, {"": B}
        keys = sorted(set(A.keys()) | set(B.keys()))
        bad = []
        for k in keys:
            if k not in A or k not in B:
                bad.append(f"{k}: missing on one side")
                continue
            x, y = A[k], B[k]
            if x.shape != y.shape or x.dtype != y.dtype:
                bad.append(f"{k}: {x.shape} {x.dtype} vs {y.shape} {y.dtype}")
            elif x.tobytes() != y.tobytes():
                if x.dtype.kind == "f":
                    d = np.nanmax(np.abs(x - y)) if x.size else 0.0
                    bad.append(f"{k}: max |diff| {d:.3g}")
                else:
                    bad.append(f"{k}: {int(np.sum(x != y))} of {x.size} differ")
        return not bad, "; ".join(bad)
    if a.suffix == ".stdout":
        la = [s for s in a.read_text().splitlines() if not _TIMING.search(s)]
        lb = [s for s in b.read_text().splitlines() if not _TIMING.search(s)]
        return la == lb, "" if la == lb else next(
            f"{x!r} vs {y!r}" for x, y in zip(la + [""] * len(lb), lb + [""] * len(la))
            if x != y)
    if a.suffix == ".ldm":
        return _same_model(a, b)
    if a.suffix == ".mp4":
        return True, "(compared as decoded frames)"
    return a.read_bytes() == b.read_bytes(), ""


def _same_model(a: Path, b: Path) -> tuple[bool, str]:
    import zipfile

    with zipfile.ZipFile(a) as za, zipfile.ZipFile(b) as zb:
        na, nb = sorted(za.namelist()), sorted(zb.namelist())
        if na != nb:
            return False, "different members"
        bad = [n for n in na if za.read(n) != zb.read(n)]
    return not bad, ", ".join(bad[:5])


def compare(a: Path, b: Path) -> int:
    names = sorted({p.name for p in a.iterdir() if p.is_file()}
                   | {p.name for p in b.iterdir() if p.is_file()})
    differ = 0
    for n in names:
        pa, pb = a / n, b / n
        if not pa.exists() or not pb.exists():
            print(f"{n:32s} MISSING in {'A' if not pa.exists() else 'B'}")
            differ += 1
            continue
        ok, why = _same(pa, pb)
        print(f"{n:32s} {'same' if ok else 'DIFFERS'} {why}")
        differ += not ok
    print(f"{len(names) - differ} of {len(names)} outputs identical")
    return 1 if differ else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("dir")
    w.add_argument("--corpus", default=str(ROOT.parent / "shared/data/choreonet"))
    w.add_argument("--quick", action="store_true", help="shorter set, no train")
    w.add_argument("--only", nargs="*", help="only these parts (live-set, live-room)")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args()
    if args.cmd == "write":
        return write(Path(args.dir).resolve(), Path(args.corpus).resolve(), args.quick,
                     set(args.only) if args.only else None)
    return compare(Path(args.a), Path(args.b))


if __name__ == "__main__":
    raise SystemExit(main())
