"""Accents on the room's beat: ``livedance live --device pulse`` against the sounded beats.

    python bench/latency.py [--data ../shared/data] [--per-genre 1] [--corpus C/1 R/3 T/2]
                            [--seconds 30] [--block 512]

Each clip (GTZAN, ``beats/gtzan/*.flac`` with its ``.beats``; ChoreoNet songs,
``choreonet/music/S/N.mp3`` with ``choreonet/beats``; the first ``--seconds``) is played into a
fresh PulseAudio null sink by a process of its own through a PortAudio output that records the
DAC time of every block (:func:`livedance.audio.live.play_timed`), so the wall-clock time each
annotated beat sounded is known, and ``livedance live --device pulse`` (style classified, as in
a room) hears the sink's monitor with ``--osc`` to a python-osc server here and ``--events``.
Per clip, after the tracker has locked (beats sounded 10 s on, gaps of the playback excluded):

* per-block processing time p50/p99 against the block's duration, and the input latency
  PortAudio reports (first sample at the converter → callback: median, p95; its nominal
  latency), from the command's summary;
* sounded beat → OSC arrival: the signed median and the |error| p95 of each ``/beat``
  message against the annotated beat nearest it (within half a beat) — compensated (what
  the receiver got) and uncompensated (the same beats on the frames that carry them, when
  they reached the sinks: the event log's ``emitted_at`` of the same beat index, the one
  nearest in time, as a piece counts its beats afresh);
* CPU share of the whole process (``wait4``: user + system over its wall time, the model
  load included) and while the music played (``/proc``);
* the same clip through ``livedance live CLIP --no-audio --read-ahead 0`` (the same blocks,
  no device: the wall clock is the truth) in the same run, as the baseline.

Needs PulseAudio (``pactl``) and PortAudio's ``pulse`` device; prints what it cannot run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.audio.io import load_audio, write_audio  # noqa: E402
from livedance.data.beatfile import read_beats  # noqa: E402

LOCKED_S = 10.0
PLAY = ("import json, sys; from livedance.audio.live import play_timed; "
        "print(json.dumps(play_timed(sys.argv[1], json.load(open(sys.argv[2])), nice=-10)))")


class Beats:
    """A python-osc server on 127.0.0.1 recording ``(time.time(), index)`` of each beat."""

    def __init__(self):
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import BlockingOSCUDPServer

        self.got: list[tuple[float, int]] = []
        d = Dispatcher()
        d.map("/livedance/beat", lambda _a, k, *rest: self.got.append((time.time(), int(k))))
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.port = self.server.server_address[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a running process (``/proc/PID/stat``), or nan."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def run_live(cmd: list[str], env: dict, on_ready=None, timeout: float = 120.0) -> dict:
    """Run ``livedance live …``; ``on_ready()`` once its first line is out (the input is
    open), its return value kept.  Returns stdout, the CPU shares and what ``on_ready`` gave."""
    t0 = time.time()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    first = p.stdout.readline()
    c0, w0 = cpu_seconds(p.pid), time.time()
    got = on_ready() if on_ready is not None else None
    c1, w1 = cpu_seconds(p.pid), time.time()
    out = first + p.stdout.read()
    err = p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.time() - t0
    rc = os.waitstatus_to_exitcode(status)
    return {"out": out, "err": err, "rc": rc, "ready": got,
            "cpu_whole": (ru.ru_utime + ru.ru_stime) / wall,
            "cpu_music": (c1 - c0) / (w1 - w0) if w1 > w0 else float("nan"),
            "seconds": wall}


def summary_numbers(out: str) -> dict:
    """The per-block cost and the input latency from ``livedance live``'s summary."""
    r = {}
    m = re.search(r"per block: ([\d.]+) ms median, ([\d.]+) ms p99 of its ([\d.]+) ms", out)
    if m:
        r["block_p50"], r["block_p99"], r["block"] = map(float, m.groups())
    m = re.search(r"input: (\d+) ms from the converter to the callback \(median, p95 (\d+) ms;"
                  r".*?nominal (\d+) ms\).*?frames sent (\d+) ms after", out)
    if m:
        r["lat_med"], r["lat_p95"], r["lat_nominal"], r["lag"] = map(float, m.groups())
    return r


def match(times: np.ndarray, ref: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """For each of ``times`` the index of the nearest of ``ref`` and the signed error (s);
    ``-1`` where none is within half a beat."""
    if not len(times) or len(ref) < 2:
        return np.full(len(times), -1), np.zeros(len(times))
    k = np.clip(np.searchsorted(ref, times), 1, len(ref) - 1)
    k = np.where(np.abs(times - ref[k - 1]) <= np.abs(times - ref[k]), k - 1, k)
    e = times - ref[k]
    return np.where(np.abs(e) < 0.5 * period, k, -1), e


def events_of(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def device_run(clip: Path, ref: np.ndarray, block: int, tmp: Path) -> dict:
    """The clip played into a null sink and heard by ``livedance live --device pulse``."""
    sink = f"ldbench{os.getpid()}"
    mod = subprocess.run(["pactl", "load-module", "module-null-sink", f"sink_name={sink}"],
                         capture_output=True, text=True, check=True).stdout.strip()
    rx = Beats()
    try:
        (tmp / "ref.json").write_text(json.dumps(ref.tolist()))
        y, sr = load_audio(clip)
        seconds = len(y) / sr + 1.5
        env = dict(os.environ, PULSE_SOURCE=f"{sink}.monitor",
                   PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        ev = tmp / "device.jsonl"
        cmd = [sys.executable, "-m", "livedance", "live", "--device", "pulse", "--quiet",
               "--osc", f"127.0.0.1:{rx.port}", "--events", str(ev), "--force",
               "--block", str(block), "--duration", f"{seconds:.1f}"]

        def play():
            p = subprocess.run([sys.executable, "-c", PLAY, str(clip), str(tmp / "ref.json")],
                               env=dict(env, PULSE_SINK=sink), capture_output=True,
                               text=True, timeout=seconds + 60)
            return json.loads(p.stdout)

        r = run_live(cmd, env, play)
    finally:
        rx.close()
        subprocess.run(["pactl", "unload-module", mod], capture_output=True)
    played = r["ready"]
    sounded = np.array([np.nan if v is None else v for v in played["sounded"]])
    ok = np.isfinite(sounded) & (sounded >= played["started"] + LOCKED_S)
    for g in played["gaps"]:
        ok &= (sounded < g - 0.1) | (sounded > g + 2.0)
    period = float(np.median(np.diff(ref)))
    arr = np.array([w for w, _ in rx.got])
    idx = np.array([k for _, k in rx.got])
    near, e = match(arr, sounded, period)
    use = (near >= 0) & ok[np.maximum(near, 0)]
    log = events_of(ev) if ev.exists() else []
    unc = []
    for k, w, n, u in zip(idx, arr, near, use, strict=True):
        # the same beat on its frame: its index (counted afresh in each piece) nearest in time
        t = [x["emitted_at"] for x in log if x["event"] == "beat" and x["index"] == k
             and abs(x["emitted_at"] - w) < 1.0]
        if u and t:
            unc.append(min(t, key=lambda v: abs(v - w)) - sounded[n])
    unc = np.array(unc)
    return {**summary_numbers(r["out"]), "rc": r["rc"], "comp": e[use], "uncomp": unc,
            "n_ref": int(ok.sum()), "cpu_whole": r["cpu_whole"], "cpu_music": r["cpu_music"],
            "gaps": len([g for g in played["gaps"] if g > played["started"] + 3.0]),
            "err": r["err"] if r["rc"] else ""}


def baseline_run(clip: Path, ref: np.ndarray, block: int, tmp: Path) -> dict:
    """The same clip through ``livedance live CLIP --no-audio --read-ahead 0``."""
    rx = Beats()
    ev = tmp / "baseline.jsonl"
    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "livedance", "live", str(clip), "--no-audio", "--read-ahead",
           "0", "--block", str(block), "--quiet", "--osc", f"127.0.0.1:{rx.port}",
           "--events", str(ev), "--force"]
    try:
        r = run_live(cmd, env, lambda: None)
    finally:
        rx.close()
    log = events_of(ev) if ev.exists() else []
    beats = [x for x in log if x["event"] == "beat"]
    if not beats:
        return {**summary_numbers(r["out"]), "rc": r["rc"], "comp": np.zeros(0),
                "cpu_whole": r["cpu_whole"], "n_ref": 0}
    t0 = float(np.median([x["heard_at"] - x["t"] for x in beats]))  # song time 0, wall
    heard = t0 + ref
    ok = ref >= LOCKED_S
    arr = np.array([w for w, _ in rx.got])
    near, e = match(arr, heard, float(np.median(np.diff(ref))))
    use = (near >= 0) & ok[np.maximum(near, 0)]
    return {**summary_numbers(r["out"]), "rc": r["rc"], "comp": e[use],
            "cpu_whole": r["cpu_whole"], "n_ref": int(ok.sum())}


def clips(data: Path, per_genre: int, corpus: list[str]) -> list[tuple[str, Path, Path]]:
    """``(name, audio, beats)`` of the clips."""
    out = []
    g = data / "beats" / "gtzan"
    genres: dict[str, list[Path]] = {}
    for f in sorted(g.glob("*.flac")):
        genres.setdefault(f.name.split(".")[0], []).append(f)
    for fs in genres.values():
        for f in fs[:per_genre]:
            b = f.with_suffix(".beats")
            if b.is_file():
                out.append((f.stem, f, b))
    for s in corpus:
        style, n = s.split("/")
        a = data / "choreonet" / "music" / style / f"{n}.mp3"
        b = data / "choreonet" / "beats" / style / f"{n}.beats"
        if a.is_file() and b.is_file():
            out.append((s, a, b))
    return out


def ms(x: np.ndarray, q: float | None = None) -> str:
    if not len(x):
        return "-"
    v = np.median(x) if q is None else np.percentile(np.abs(x), q)
    return f"{v * 1000:+.0f}" if q is None else f"{v * 1000:.0f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--per-genre", type=int, default=1, help="GTZAN clips per genre (1)")
    ap.add_argument("--corpus", nargs="*", default=["C/1", "R/3", "T/2"])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--block", type=int, default=512)
    a = ap.parse_args()
    if shutil.which("pactl") is None or subprocess.run(["pactl", "info"],
                                                       capture_output=True).returncode:
        print("skip: no PulseAudio server (pactl info fails)")
        return 0
    todo = clips(Path(a.data), a.per_genre, a.corpus)
    if not todo:
        print(f"skip: no clips under {a.data}")
        return 0
    print(f"{len(todo)} clips, first {a.seconds:g} s each, {a.block}-sample blocks at 22.05 kHz;"
          f" errors of beats sounded {LOCKED_S:g} s on (ms; median signed, p95 of |error|)")
    head = (f"{'clip':16s}{'block p50/p99':>15s}{'input lat':>11s}{'lag':>5s}"
            f"{'comp med':>9s}{'p95':>5s}{'uncomp med':>11s}{'p95':>5s}{'cpu':>6s}{'music':>6s}"
            f" | {'no-audio med':>12s}{'p95':>5s}{'cpu':>6s}{'block p50/p99':>15s}")
    print(head)
    allc, allu, allb, rows = [], [], [], []
    for name, audio, beats in todo:
        ref, _ = read_beats(beats)
        with tempfile.TemporaryDirectory() as td:
            tmp = Path(td)
            y, sr = load_audio(audio, duration=a.seconds, allow_truncated=True)
            clip = tmp / "clip.wav"
            write_audio(clip, y, sr)
            ref = ref[ref < len(y) / sr]
            d = device_run(clip, ref, a.block, tmp)
            b = baseline_run(clip, ref, a.block, tmp)
        rows.append((d, b))
        allc.append(d["comp"])
        allu.append(d["uncomp"])
        allb.append(b["comp"])
        note = "" if not d["rc"] else f"  (exit {d['rc']}: {d['err'].strip()[-80:]})"
        note += f"  ({d['gaps']} playback gaps)" if d["gaps"] else ""
        nan = float("nan")
        g = {k: d.get(k, nan) for k in ("block_p50", "block_p99", "block", "lat_med",
                                          "lat_p95", "lag")}
        print(f"{name:16s}{g['block_p50']:7.1f}/{g['block_p99']:<4.1f} of {g['block']:.0f}"
              f"{g['lat_med']:6.0f}/{g['lat_p95']:<4.0f}{g['lag']:5.0f}"
              f"{ms(d['comp']):>9s}{ms(d['comp'], 95):>5s}{ms(d['uncomp']):>11s}"
              f"{ms(d['uncomp'], 95):>5s}{100 * d['cpu_whole']:5.0f}%{100 * d['cpu_music']:5.0f}%"
              f" | {ms(b['comp']):>12s}{ms(b['comp'], 95):>5s}{100 * b['cpu_whole']:5.0f}%"
              f"{b.get('block_p50', nan):8.1f}/{b.get('block_p99', nan):<4.1f}"
              f"  {len(d['comp'])}/{d['n_ref']} beats{note}", flush=True)
    c, u, bb = np.concatenate(allc), np.concatenate(allu), np.concatenate(allb)
    dd = [d for d, _ in rows]
    bl = [b for _, b in rows]

    def med(key, rs):
        v = [r[key] for r in rs if key in r]
        return float(np.median(v)) if v else float("nan")

    print(f"{'all (pooled)':16s}{med('block_p50', dd):7.1f}/{med('block_p99', dd):<4.1f}"
          f" of {med('block', dd):.0f}{med('lat_med', dd):6.0f}/{med('lat_p95', dd):<4.0f}"
          f"{med('lag', dd):5.0f}{ms(c):>9s}{ms(c, 95):>5s}{ms(u):>11s}{ms(u, 95):>5s}"
          f"{100 * med('cpu_whole', dd):5.0f}%{100 * med('cpu_music', dd):5.0f}%"
          f" | {ms(bb):>12s}{ms(bb, 95):>5s}{100 * med('cpu_whole', bl):5.0f}%"
          f"{med('block_p50', bl):8.1f}/{med('block_p99', bl):<4.1f}  {len(c)} beats")
    print(f"compensated |error| median {np.median(np.abs(c)) * 1000:.1f} ms; no-audio baseline "
          f"|error| median {np.median(np.abs(bb)) * 1000:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
