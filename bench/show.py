"""The show's timing, each against a baseline measured in the same run.

    python bench/show.py tap [--data ../shared/data]   # what a tap-tempo hint does to the tracker
    python bench/show.py link [--song FILE] [--seconds 40]  # Link phase error, MIDI tick jitter
    python bench/show.py control [--seconds 10]        # control latency, and under a flood
    python bench/show.py all

* **tap** — the online beat tracker on the GTZAN clips with human beats: plain, and with four
  taps (±20 ms of human jitter) at 8 s at the annotated tempo, and at double it (a wrong hint).
  Per condition: clips whose tempo after 12 s is the annotated one / double / half / other, and
  the beat F-measure (mir_eval, ±70 ms) after 12 s.  Both the hand-made cue tracker
  (``activation=None``, never trained on these clips) and the shipped learned tracker (trained
  on them: optimistic) are run.
* **link** — the live engine's frames of a song (tracked beats, dance clock) played on the
  wall clock through :class:`~livedance.sinks.link.LinkSink` and
  :class:`~livedance.sinks.midiclock.MidiClockSink` inside a private network namespace, with a
  second Link peer sampling the session every 10 ms.  Link: the peer's beat position at each
  tracked beat (should be a whole number), against the same error of the dance clock itself
  (the baseline: the session follows the dance clock).  MIDI: each clock's send time against
  the time its beat position is due (jitter), against a plain timer thread ticking at a fixed
  48 Hz with the same sleeps (the machine's floor); and clock ``24 k`` against tracked beat
  ``k``, against the dance clock's own error.
* **control** — ``/livedance/variation`` every 50 ms to the control server of an engine
  playing in real time (512-sample blocks, no read-ahead): arrival → applied at the engine's
  block boundary, send → arrival, ping → pong round trip, against a plain UDP echo round trip
  on loopback; then with 10,000 junk messages a second aimed at a socket nobody reads (what
  flooding costs the machine) and at the control port (frame lateness and drops too).

Numbers from one run on a shared 2-core machine: they move with its load.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def pct(x, q):
    x = np.asarray(x, float)
    return float(np.percentile(x, q)) if len(x) else float("nan")


# --------------------------------------------------------------------------------------------
# tap
# --------------------------------------------------------------------------------------------
def _track(y, sr, activation, taps_bpm=None, at=8.0, seed=0):
    """Online beats of ``y``; with ``taps_bpm`` four taps at that tempo from ``at`` s (human
    jitter ±20 ms) hint the tracker when the analysis reaches the fourth."""
    from livedance.audio.beats import OnlineBeatTracker
    from livedance.live.control import ShowState

    tr = OnlineBeatTracker(sr, activation=activation)
    rng = np.random.default_rng(seed)
    taps = None if taps_bpm is None else \
        at + 60.0 / taps_bpm * np.arange(4) + rng.normal(0, 0.02, 4)
    sh = ShowState()
    done = taps is None
    for i in range(0, len(y), 512):
        tr.process_online(y[i:i + 512], last=i + 512 >= len(y))
        if not done and (i + 512) / sr >= taps[-1]:
            bpm = None
            for t in taps:
                bpm = sh.tap(float(t))
            tr.hint_tempo(bpm)
            done = True
    return tr.result().beats


def _octave(beats, ref_bpm, after=12.0):
    b = beats[beats >= after]
    if len(b) < 4:
        return "none", float("nan")
    bpm = 60.0 / np.median(np.diff(b))
    r = np.log2(bpm / ref_bpm)
    for name, c in (("right", 0.0), ("double", 1.0), ("half", -1.0)):
        if abs(r - c) < 0.06:
            return name, bpm
    return "other", bpm


def bench_tap(data: Path) -> None:
    import mir_eval

    from livedance.audio.io import load_audio
    from livedance.data.beatfile import read_beats

    d = data / "beats" / "gtzan"
    if not d.is_dir():
        print(f"tap: skip ({d} not found)")
        return
    clips = sorted(d.glob("*.flac"))
    print(f"tap tempo: {len(clips)} GTZAN clips, 4 taps at 8 s (±20 ms jitter); tempo and beat "
          "F after 12 s")
    for act, label in ((None, "cue tracker (not trained on these clips)"),
                       ("default", "learned tracker (trained on these clips: optimistic)")):
        rows = {c: [] for c in ("no hint", "taps at the tempo", "taps at double (wrong)")}
        for f in clips:
            y, sr = load_audio(f, sr=22050)
            ann = read_beats(f.with_suffix(".beats"))
            ref = np.asarray(ann[0], float)
            ref_bpm = 60.0 / np.median(np.diff(ref))
            for cond, hint in (("no hint", None), ("taps at the tempo", ref_bpm),
                               ("taps at double (wrong)", 2 * ref_bpm)):
                if hint is not None and not 40 <= hint <= 250:
                    hint = None  # a tap tempo the control refuses
                b = _track(y, sr, act, hint)
                octv, _ = _octave(b, ref_bpm)
                r = mir_eval.beat.trim_beats(ref[ref >= 12.0], 0.0)
                e = b[b >= 12.0]
                F = mir_eval.beat.f_measure(r, e) if len(e) else 0.0
                rows[cond].append((octv, F))
        print(f"  {label}:")
        print(f"    {'condition':26s} {'right':>6s} {'double':>7s} {'half':>5s} {'other':>6s} "
              f"{'beat F after 12 s':>18s}")
        for cond, r in rows.items():
            n = {k: sum(1 for o, _ in r if o == k) for k in ("right", "double", "half")}
            other = len(r) - sum(n.values())
            print(f"    {cond:26s} {n['right']:6d} {n['double']:7d} {n['half']:5d} {other:6d} "
                  f"{100 * np.mean([F for _, F in r]):18.1f}")


# --------------------------------------------------------------------------------------------
# link + MIDI (in a private network namespace)
# --------------------------------------------------------------------------------------------
PEER = textwrap.dedent("""
    import json, os, sys, time
    import link
    out, stop = sys.argv[1], sys.argv[2]
    L = link.Link(97.0); L.enabled = True
    clk = L.clock(); rows = []
    t_end = time.time() + 600
    while time.time() < t_end and not os.path.exists(stop):
        st = L.captureAppSessionState()
        a = time.time(); m = clk.micros(); b = time.time()
        rows.append([0.5 * (a + b), st.tempo(), st.beatAtTime(m, 4.0), L.numPeers()])
        time.sleep(0.01)
    json.dump(rows, open(out, "w"))
""")


def _engine_frames(song: Path, seconds: float):
    """The live engine's frames (60 fps, style C, no read-ahead) and tracked beats of the
    first ``seconds`` of ``song``."""
    from livedance.audio.io import load_audio
    from livedance.learn.modelfile import default_model_path, load_model
    from livedance.live.engine import SR, LiveEngine

    y, _ = load_audio(song, sr=SR, duration=seconds)
    eng = LiveEngine(load_model(default_model_path()), fps=60, style="C")
    frames = eng.process(y)
    return frames, np.asarray(eng.beats, float).copy()


def link_worker(args) -> None:
    """Inside the namespace: play the saved frames through Link and MIDI, record."""
    from _show import Record

    from livedance.frames import Frame, Kinematics
    from livedance.sinks.link import LinkSink
    from livedance.sinks.midiclock import MidiClockSink
    from livedance.sinks.player import Player, WallClock

    z = np.load(args.frames)
    n = len(z["time_s"])
    I3 = np.zeros((24, 3, 3))
    kin = Kinematics.given(np.zeros((24, 3)), I3, I3)
    frames = [Frame(i, float(z["time_s"][i]), np.zeros(60), kin, 0, "",
                    float(z["beat"][i]), int(z["bib"][i]), float(z["phase"][i]),
                    int(z["meter"][i]), float(z["bpm"][i]), float(z["beat_time"][i]), "C", 60.0,
                    None if z["start"][i] < 0 else int(z["start"][i])) for i in range(n)]

    class Src:
        fps, t0, n_frames = 60.0, 0.0, n

        def frame(self, i):
            return frames[i]

    class Port:
        def __init__(self):
            self.got = []

        def send(self, msg):
            self.got.append((time.monotonic(), msg.type))

    time.sleep(1.0)
    port = Port()
    rec, ls = Record(), LinkSink()
    midi = MidiClockSink(port=port)
    mono_minus_wall = time.monotonic() - time.time()
    Player(Src(), [ls, midi, rec], WallClock(0.0)).run()
    # the floor: a plain thread ticking at 48 Hz with the same sleep strategy
    floor = []
    t0 = time.monotonic() + 0.05
    for k in range(int(5 * 48)):
        due = t0 + k / 48.0
        w = due - time.monotonic()
        if w > 0.003:
            threading.Event().wait(w - 0.002)
        w = due - time.monotonic()
        if w > 0:
            time.sleep(w)
        floor.append(time.monotonic() - due)
    json.dump({"wall": [f.wall_time for f, _ in rec.got], "index": [f.index for f, _ in rec.got],
               "clocks": [t for t, k in port.got if k == "clock"],
               "mono_minus_wall": mono_minus_wall, "floor": floor, "peers": ls.peers,
               "late": midi.late, "ticks": midi.ticks}, open(args.out, "w"))


def bench_link(song: Path, seconds: float) -> None:
    from livedance.live.engine import SR  # noqa: F401 - the engine loads before the namespace

    if not song.exists():
        print(f"link: skip ({song} not found)")
        return
    base = ["unshare", "-n"] if os.geteuid() == 0 else ["unshare", "-rn"]
    setup = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"
    r = subprocess.run([*base, "sh", "-c", setup], capture_output=True, text=True)
    if r.returncode:
        print(f"link: skip (no private network namespace: {r.stderr.strip()})")
        return
    frames, beats = _engine_frames(song, seconds)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        np.savez(d / "frames.npz", time_s=[f.time_s for f in frames],
                 beat=[f.beat for f in frames], bib=[f.beat_in_bar for f in frames],
                 phase=[f.bar_phase for f in frames], meter=[f.meter for f in frames],
                 bpm=[f.bpm for f in frames], beat_time=[f.beat_time for f in frames],
                 start=[-1 if f.beat_start is None else f.beat_start for f in frames])
        (d / "peer.py").write_text(PEER)
        stop = d / "stop"
        cmd = (f"{setup} && {sys.executable} {d / 'peer.py'} {d / 'b.json'} {stop} & "
               f"{sys.executable} {Path(__file__).resolve()} link-worker --frames "
               f"{d / 'frames.npz'} --out {d / 'a.json'}; touch {stop}; wait")
        r = subprocess.run([*base, "sh", "-c", cmd], capture_output=True, text=True, cwd=ROOT)
        if r.returncode:
            print("link: failed", r.stderr[-2000:])
            return
        a = json.loads((d / "a.json").read_text())
        b = np.array(json.loads((d / "b.json").read_text()))
    t = np.array([f.time_s for f in frames])
    clock = np.array([f.beat if f.has_beat else np.nan for f in frames])
    idx = np.array(a["index"])
    wall = np.array(a["wall"])  # when each played frame was due
    w0 = float(np.median(wall - t[idx]))  # wall time of stream time 0
    # tracked beats inside the danced span (the clock follows beats after its first two)
    ok = np.isfinite(clock)
    tb = beats[(beats > t[ok][0] + 2.0) & (beats < t[idx[-1]] - 0.5)]
    dc = np.interp(tb, t, np.where(ok, clock, np.nan))
    base_err = dc - np.round(dc)  # the dance clock at the tracked beats (beats)
    period = 60.0 / np.interp(tb, t, [f.bpm for f in frames])
    peer_b = np.interp(tb + w0, b[:, 0], b[:, 2])
    link_err = peer_b - np.round(peer_b)
    good = np.isfinite(base_err)
    print(f"link: {song.name}, {seconds:g} s of live-engine frames (style C, no read-ahead), "
          f"{good.sum()} tracked beats; the second peer saw {int(b[:, 3].max())} peer(s)")
    print(f"  {'':44s} {'median |err| ms':>16s} {'p95 ms':>8s}")
    for name, e in (("dance clock at the tracked beats (baseline)", base_err),
                    ("Link peer's beat at the tracked beats", link_err)):
        ms = np.abs(e[good]) * period[good] * 1000
        print(f"  {name:44s} {np.median(ms):16.1f} {pct(ms, 95):8.1f}")
    lb = np.interp(t[idx] + w0, b[:, 0], b[:, 2])
    cl = clock[idx]
    m = np.isfinite(cl) & (t[idx] > t[ok][0] + 2.0)
    dev = (lb[m] - cl[m]) - np.round(lb[m] - cl[m])
    ms = np.abs(dev) * 60.0 / np.array([f.bpm for f in frames])[idx][m] * 1000
    print(f"  {'Link peer against the dance clock, per frame':44s} {np.median(ms):16.1f} "
          f"{pct(ms, 95):8.1f}")
    # MIDI: each clock against the time its position n/24 is due on the dance clock
    clocks = np.array(a["clocks"]) - a["mono_minus_wall"]  # wall-clock send times
    fb = clock[idx]
    fw = wall
    mm = np.isfinite(fb)
    k0 = int(np.ceil(fb[mm][0] * 24 - 1e-6))
    pos = (k0 + np.arange(len(clocks))) / 24.0
    # the run of beats the clocks belong to: the first one (no pause in this song)
    due = np.interp(pos, fb[mm], fw[mm], left=np.nan, right=np.nan)
    jit = (clocks - due)[np.isfinite(due)] * 1000
    floor = np.array(a["floor"]) * 1000
    print(f"  MIDI: {a['ticks']} clocks ({a['late']} more than 2 ms late)")
    print(f"  {'':44s} {'median |Δ| ms':>16s} {'p99 ms':>8s} {'> 10 ms':>8s}")
    for name, e in (("timer thread at 48 Hz (baseline floor)", floor),
                    ("MIDI clock against its due time", jit)):
        print(f"  {name:44s} {np.median(np.abs(e)):16.2f} {pct(np.abs(e), 99):8.2f} "
              f"{int(np.sum(np.abs(e) > 10)):8d}")
    print("  (a clock's due time is where the dance clock finally put its position; a clock sent "
          "while the clock later held back is early by the hold)")
    kk = np.round(tb * 0 + np.interp(tb, t, np.where(ok, clock, np.nan)))
    n = (24 * kk - k0).astype(int)
    okn = good & (n >= 0) & (n < len(clocks))
    e24 = (clocks[n[okn]] - (tb[okn] + w0)) * 1000
    print(f"  {'MIDI clock 24k at tracked beat k':44s} {np.median(np.abs(e24)):16.1f} "
          f"{pct(np.abs(e24), 95):8.1f}")


# --------------------------------------------------------------------------------------------
# control
# --------------------------------------------------------------------------------------------
def _echo_rtt(n=2000) -> np.ndarray:
    """Round trip of a plain UDP echo on loopback (s)."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    srv.bind(("127.0.0.1", 0))
    stop = threading.Event()

    def echo():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                d, a = srv.recvfrom(2048)
            except TimeoutError:
                continue
            srv.sendto(d, a)

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    c.settimeout(1.0)
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        c.sendto(b"/ping\x00\x00\x00,\x00\x00\x00", srv.getsockname())
        c.recvfrom(2048)
        out.append(time.perf_counter() - t0)
        time.sleep(0.001)
    stop.set()
    th.join()
    return np.array(out)


def bench_control(seconds: float) -> None:
    from livedance.audio.synth import make_tune
    from livedance.learn.modelfile import default_model_path, load_model
    from livedance.live.engine import SR

    model = load_model(default_model_path())
    y = make_tune(bpm=124, meter=4, bars=int(seconds / 1.9) + 3, sr=SR, seed=8).y
    rtt = _echo_rtt()
    print(f"control: {seconds:g} s of live playing, /livedance/variation every 50 ms, a ping "
          "every 100 ms")
    print(f"  {'':44s} {'median ms':>10s} {'p95 ms':>8s} {'p99 ms':>8s}")
    print(f"  {'plain UDP echo round trip (baseline)':44s} {np.median(rtt) * 1e3:10.2f} "
          f"{pct(rtt, 95) * 1e3:8.2f} {pct(rtt, 99) * 1e3:8.2f}")
    for flood, at_us in ((0, True), (10000, False), (10000, True)):
        st, lat, pg, lf, counts, n_flood = _control_run(model, y, seconds, flood, at_us)
        tag = ("a flood of 10,000/s at the control port" if at_us else
               "the same flood at a socket nobody reads") if flood else "no flood"
        print(f"  [{tag}] frames sent {st.sent}, dropped {st.dropped}"
              + (f"; flood: {n_flood} sent, {counts.received} read, "
                 f"{counts.flood} over the rate limit" if flood and at_us else ""))
        for name, e in (("arrival → applied at a block boundary", lat),
                        ("ping → pong round trip", pg), ("frame lateness", lf)):
            print(f"  {name:44s} {np.median(e) * 1e3:10.2f} {pct(e, 95) * 1e3:8.2f} "
                  f"{pct(e, 99) * 1e3:8.2f}")


class _Late:
    """A sink keeping how late each frame was sent (s)."""

    name, every_frame = "late", False

    def __init__(self):
        self.late = []

    def open(self):
        return self

    def send(self, f):
        self.late.append(time.time() - f.wall_time)

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *e):
        pass


def _client(addr, stop, pongs):
    """Sends /livedance/variation every 50 ms and a ping every 100 ms (keeps the RTTs)."""
    from test_show_control import _msg

    c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    c.settimeout(0.05)
    k = 0
    while not stop.is_set():
        c.sendto(_msg("/livedance/variation", 0.5), addr)
        if k % 2 == 0:
            t0 = time.perf_counter()
            c.sendto(_msg("/livedance/ping"), addr)
            try:
                c.recvfrom(4096)
                pongs.append(time.perf_counter() - t0)
            except TimeoutError:
                pass
        k += 1
        time.sleep(0.05)


def _control_run(model, y, seconds, flood, at_us=True):
    from test_show_control import FLOOD

    from livedance.live.control import ControlInbox, ControlServer, ShowStatus
    from livedance.live.engine import LiveEngine
    from livedance.live.source import EngineSource
    from livedance.sinks.player import Player, WallClock

    eng = LiveEngine(model, fps=60, style="C", threaded=True)
    inbox = ControlInbox()
    status = ShowStatus(eng)
    srv = ControlServer("127.0.0.1", 0, inbox, styles=model.style.styles_,
                        state=status.snapshot, log=lambda line: None)
    eng.attach_control(inbox)
    late = _Late()
    src = EngineSource(eng, (y[i:i + 512] for i in range(0, len(y), 512)))
    src.frame(0)
    srv.start()
    stop, pongs = threading.Event(), []
    th = threading.Thread(target=_client, args=(srv.address, stop, pongs), daemon=True)
    th.start()
    proc = None
    aside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    aside.bind(("127.0.0.1", 0))
    if flood:
        port = srv.address[1] if at_us else aside.getsockname()[1]
        proc = subprocess.Popen([sys.executable, "-c", FLOOD, str(port), str(flood),
                                 str(seconds)], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    st = Player(src, [status, late], WallClock(0.0)).run(max_frames=int(seconds * 60))
    stop.set()
    th.join()
    n_flood = int(proc.communicate(30)[0].split()[0]) if proc else 0
    srv.stop()
    eng.close()
    aside.close()
    return (st, np.array(eng.show.latency), np.array(pongs), np.array(late.late), srv.counts,
            n_flood)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["tap", "link", "control", "all", "link-worker"])
    ap.add_argument("--data", default=os.environ.get("LIVEDANCE_SHARED",
                                                    str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--song", help="song for the link bench (default: ChoreoNet C/1)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--frames")
    ap.add_argument("--out")
    args = ap.parse_args()
    data = Path(args.data)
    if args.what == "link-worker":
        return link_worker(args)
    if args.what in ("tap", "all"):
        bench_tap(data)
    if args.what in ("link", "all"):
        song = Path(args.song) if args.song else data / "choreonet" / "music" / "C" / "1.mp3"
        bench_link(song, args.seconds or 40.0)
    if args.what in ("control", "all"):
        bench_control(args.seconds or 10.0)


if __name__ == "__main__":
    main()
