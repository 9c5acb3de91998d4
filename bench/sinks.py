"""Per-frame cost of the streaming sinks, against forward kinematics of one frame in the same run.

    python bench/sinks.py [--frames 1200] [--repeat 3]

A synthetic dance on the canonical skeleton (smooth random poses, figures and beats) is sent
frame by frame through each stage.  Printed per stage: CPU time per frame (µs, best of
``--repeat``, one core: BLAS threads are off), its ratio to the baseline — ``Skeleton.fk`` of a
single frame, measured in the same run — and the fraction of one core the stage needs at
60 fps.  Stages: the frame source (block-vectorised FK + the Frame), a frame built from one
pose at a time (what a live source does: :func:`~livedance.frames.fast_fk`), OSC packing
(template) and packing + UDP send to 127.0.0.1, the same bundle built with python-osc's
builders (what the template replaces; same quaternion code), VMC packing and sending, BVH
recording to a temp file; and the show's sinks: OSC with time-tagged beat bundles
(``--osc-ahead``), Resolume, the MIDI clock (its per-frame re-plan and its ticking thread),
Ableton Link (a session object never enabled, so no multicast leaves the benchmark) and the
event log.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def dance(n: int):
    from livedance.frames import MotionSource
    from livedance.motion.skeleton import canonical_skeleton
    from livedance.motion.synthesize import Motion

    sk = canonical_skeleton()
    rng = np.random.default_rng(0)
    t = np.arange(n) / 60.0
    a = sk.zero_pose(n) + rng.uniform(0.05, 0.5, sk.n_dof) * np.sin(
        2 * np.pi * 0.8 * t[:, None] + rng.uniform(0, 6.3, sk.n_dof))
    labels = np.array([f"C-{1 + i // 240}" for i in range(n)])
    beats = np.arange(0.0, n / 60.0 + 1.0, 0.5)
    m = Motion(a, 60.0, 0.0, labels, t / 0.5, np.array([]))
    return sk, m, lambda: MotionSource(m, sk, beats, (np.arange(len(beats)) % 4) + 1, "C", 4)


def per_frame(fn, n: int, repeat: int) -> float:
    """Best CPU seconds per frame of ``fn(i)`` over ``n`` frames."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        for i in range(n):
            fn(i)
        best = min(best, (time.process_time() - t0) / n)
    return best


def python_osc_bundle(prefix: str, names, f) -> bytes:
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message_builder import OscMessageBuilder

    from livedance.sinks.base import quat_from_matrix

    b = OscBundleBuilder(IMMEDIATELY)
    m = OscMessageBuilder(f"{prefix}/frame")
    m.add_arg(f.index, "i")
    for v in (f.time_s, f.beat, f.bar_phase):
        m.add_arg(float(v), "f")
    b.add_content(m.build())
    m = OscMessageBuilder(f"{prefix}/pose")
    for v in f.angles:
        m.add_arg(float(v), "f")
    b.add_content(m.build())
    q = quat_from_matrix(f.rotations)
    for j, nm in enumerate(names):
        m = OscMessageBuilder(f"{prefix}/joint/{nm}")
        for v in (*f.positions[j], *q[j]):
            m.add_arg(float(v), "f")
        b.add_content(m.build())
    return b.build().dgram


def show_rows(frames, n: int, repeat: int) -> list[tuple[str, float]]:
    """The show's sinks (issue 13): OSC with time-tagged beats, Resolume, MIDI clock, Link
    (a session not enabled: no network traffic), the event log, the control's status."""
    import dataclasses

    import link

    from livedance.sinks.eventlog import EventLog
    from livedance.sinks.link import LinkSink
    from livedance.sinks.midiclock import MidiClockSink
    from livedance.sinks.osc import OscSink
    from livedance.sinks.resolume import ResolumeSink

    w0 = time.time()
    frames = [dataclasses.replace(f, wall_time=w0 + i / 60.0) for i, f in enumerate(frames)]
    port = 9
    rows = []
    osc = OscSink("127.0.0.1", port, ahead=0.1)  # the canonical skeleton, as the frames
    rows.append(("OSC pack + send, --osc-ahead 100", per_frame(lambda i: osc.send(frames[i]),
                                                              n, repeat)))
    res = ResolumeSink("127.0.0.1", port)
    rows.append(("Resolume (tempo, resync)", per_frame(lambda i: res.send(frames[i]), n,
                                                       repeat)))

    class Null:
        def send(self, msg):
            pass

    midi = MidiClockSink(port=Null())
    rows.append(("MIDI clock: per frame (re-plan)", per_frame(lambda i: midi.send(frames[i]), n,
                                                             repeat)))
    midi = MidiClockSink(port=Null())  # its thread ticking for 2 s: CPU per frame-time
    midi.open()
    midi.send(dataclasses.replace(frames[0], wall_time=time.time()))
    c0, t0 = time.process_time(), time.perf_counter()
    while time.perf_counter() - t0 < 2.0:
        time.sleep(0.01)
    cpu = time.process_time() - c0
    midi.close()
    rows.append((f"MIDI clock: its thread ({midi.ticks / 2:.0f} clocks/s)", cpu / 120.0))
    ls = LinkSink(session=link.Link(120.0))  # never enabled: no multicast from a benchmark
    rows.append(("Link (capture, tempo, phase, commit)", per_frame(lambda i: ls.send(frames[i]),
                                                                   n, repeat)))
    with tempfile.TemporaryDirectory() as d:
        k = iter(range(10 ** 6))

        def ev(i, state={}):  # noqa: B006 - one log per repeat
            if i == 0:
                if "log" in state:
                    state["log"].close()
                state["log"] = EventLog(Path(d) / f"e{next(k)}.jsonl").open()
            state["log"].send(frames[i])

        rows.append(("event log (a flushed line per beat)", per_frame(ev, n, repeat)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1200)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from livedance.sinks.bvhstream import BvhRecorder
    from livedance.sinks.osc import OscSink
    from livedance.sinks.vmc import VmcSink

    n = args.frames
    sk, m, make_source = dance(n)
    src = make_source()
    frames = [src.frame(i) for i in range(n)]
    base = per_frame(lambda i: sk.fk(m.angles[i]), n, args.repeat)
    port = 9  # the discard port on 127.0.0.1: nothing listens, unconnected UDP ignores it
    osc = OscSink("127.0.0.1", port, skeleton=sk)
    vmc = VmcSink("127.0.0.1", port, skeleton=sk)
    rows = []

    def source_frames(i):
        nonlocal src
        if i == 0:
            src = make_source()  # a cold cache: FK blocks are computed inside the timing
        src.frame(i)

    rows.append(("frame source (block FK + Frame)", per_frame(source_frames, n, args.repeat)))
    from livedance.frames import FrameBuilder

    fb = FrameBuilder(sk, 60.0)
    rows.append(("FrameBuilder (one pose: fast FK + Frame)",
                 per_frame(lambda i: fb.build([i / 60.0], m.angles[i:i + 1], ["C-1"],
                                              [i / 30.0], [1], [120.0], ["C"]), n,
                           args.repeat)))
    rows.append(("OSC pack (template)", per_frame(lambda i: osc.pack(frames[i]), n,
                                                  args.repeat)))
    rows.append(("OSC pack + UDP send", per_frame(lambda i: osc.send(frames[i]), n,
                                                  args.repeat)))
    rows.append(("OSC bundle with python-osc builders",
                 per_frame(lambda i: python_osc_bundle("/livedance", sk.names, frames[i]), n,
                           args.repeat)))
    rows.append(("VMC pack", per_frame(lambda i: vmc.pack(frames[i]), n, args.repeat)))
    rows.append(("VMC pack + UDP send", per_frame(lambda i: vmc.send(frames[i]), n,
                                                  args.repeat)))
    with tempfile.TemporaryDirectory() as d:
        recs = iter(range(10 ** 6))

        def bvh(i, state={}):  # noqa: B006 - one recorder per repeat
            if i == 0:
                if "rec" in state:
                    state["rec"].close()
                state["rec"] = BvhRecorder(Path(d) / f"t{next(recs)}.bvh", sk, 60.0).open()
            state["rec"].send(frames[i])

        rows.append(("BVH record (append a row)", per_frame(bvh, n, args.repeat)))
    rows += show_rows(frames, n, args.repeat)
    print(f"{n} frames, canonical skeleton ({sk.n_joints} joints, {sk.n_dof} channels); "
          f"OSC bundle {len(osc.pack(frames[1]))} B, VMC bundle {len(vmc.pack(frames[1]))} B")
    print(f"baseline: Skeleton.fk of one frame = {base * 1e6:.1f} µs")
    print(f"{'stage':42s} {'µs/frame':>9s} {'× FK':>7s} {'core @60fps':>12s}")
    for name, t in rows:
        print(f"{name:42s} {t * 1e6:9.1f} {t / base:7.2f} {t * 60:11.2%}")
    osc.close()
    vmc.close()


if __name__ == "__main__":
    main()
