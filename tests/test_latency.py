"""Accents on the room's beat: the input latency PortAudio reports, compensated.

Unit tests of the parts (the converter timeline, the input clock, the OSC beats of late frames,
``--latency-offset``), then replay-based tests through a real sound device: a signal played
into a PulseAudio null sink through a PortAudio output whose DAC time of every block is
recorded (:class:`~livedance.audio.live.TimedPlayback`), so the true time each beat sounded is
known, and heard from the sink's monitor — by :class:`~livedance.audio.live.LiveInput`, and by
``livedance live --device pulse`` with a python-osc server receiving its beats.  They skip,
with the reason, where PulseAudio, its null sink or PortAudio's ``pulse`` device are missing
(``tests/conftest.py``).
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from _show import GridSource, Record
from _udp import Receiver

from livedance.audio.live import InputTimeline
from livedance.audio.synth import click_track
from livedance.cli import main
from livedance.errors import LivedanceError
from livedance.sinks.osc import OscSink
from livedance.sinks.player import InputClock, Player

ROOT = Path(__file__).resolve().parents[1]
SR = 22050


# ---------------------------------------------------------------------------------------------
# the parts
# ---------------------------------------------------------------------------------------------
def _feed(tl: InputTimeline, n_blocks: int, t0: float, delay: float = 0.03, block: int = 512,
          jitter=None, skew: float = 0.0) -> None:
    """Blocks whose first sample reached the converter at ``t0 + index / sr`` (PortAudio's
    clock = the wall clock + ``skew``), delivered ``delay`` s later, their callbacks late by
    ``jitter`` (s, one per block; the GIL)."""
    for i in range(n_blocks):
        s = tl.samples
        adc = t0 + s / tl.sr + skew
        cur = adc + delay
        late = 0.0 if jitter is None else float(jitter[i])
        tl.add(block, adc, cur, cur - skew + late)


def test_the_timeline_maps_stream_time_through_each_blocks_adc_time():
    tl = InputTimeline(SR)
    assert math.isnan(tl.wall_of(0.0)) and math.isnan(tl.latency())
    rng = np.random.default_rng(0)
    # PortAudio's clock 1000 s off the wall clock; callbacks up to 5 ms late (but some on time)
    _feed(tl, 200, t0=5000.0, skew=1000.0, jitter=rng.uniform(0, 0.005, 200) * (
        rng.random(200) > 0.1))
    assert tl.wall_of(1.0) == pytest.approx(5001.0, abs=1e-6)
    assert tl.latency() == pytest.approx(0.03) and tl.reported
    assert tl.heard == pytest.approx(200 * 512 / SR)
    # the first blocks of a stream reported 300 ms off (PulseAudio's ALSA plugin does): after
    # half the window the median is back on the true timeline
    tl = InputTimeline(SR, window=32)
    for i in range(40):
        s = tl.samples
        tl.add(512, 100.0 + s / SR - (0.3 if i < 8 else 0.0), 100.0 + s / SR + 0.03,
               100.0 + s / SR + 0.03)
    assert tl.base == pytest.approx(100.0, abs=1e-9)
    # a block dropped before delivery: the stream skips its samples, the next block says so
    tl = InputTimeline(SR, window=4)
    _feed(tl, 10, t0=0.0)
    lost = 512 / SR
    for _ in range(10):
        s = tl.samples
        tl.add(512, s / SR + lost, s / SR + lost + 0.03, s / SR + lost + 0.03)
    assert tl.wall_of(0.0) == pytest.approx(lost, abs=1e-9)
    # the histories are bounded: a night's early blocks no longer count
    tl = InputTimeline(SR, offset_window=256)
    _feed(tl, 1000, t0=0.0, delay=0.2)
    _feed(tl, 256, t0=0.0, delay=0.03)
    assert tl.latency(100) == pytest.approx(0.03) and tl.blocks == 1256


def test_without_an_adc_time_a_block_is_taken_to_start_one_block_before_its_callback():
    tl = InputTimeline(SR)
    tl.add(512, 0.0, 50.0, 50.0)
    assert not tl.reported
    assert tl.wall_of(0.0) == pytest.approx(50.0 - 512 / SR)
    tl = InputTimeline(SR)
    tl.add(512, 0.0, 0.0, 7.0)  # no stream time at all: the arrival
    assert tl.wall_of(0.0) == pytest.approx(7.0 - 512 / SR) and not tl.reported


def test_the_input_clock_follows_the_room_by_the_reported_latency_and_never_runs_back():
    tl = InputTimeline(SR)
    now = time.time()
    _feed(tl, 50, t0=now - 50 * 512 / SR - 0.03, delay=0.03)  # the last block just arrived
    clock = InputClock(tl, offset=0.02, margin=0.023).start()
    t = clock.time()
    assert clock.lag == pytest.approx(0.03 + 0.023 + 0.02)
    # the frame of stream time t is heard (less the offset) at wall_of(t), sent lag after
    assert clock.wall_of(t) == pytest.approx(tl.wall_of(t) - 0.02)
    assert time.time() - clock.wall_of(t) == pytest.approx(clock.lag, abs=0.005)
    # the input gets later: the lag grows at once; it shrinks slowly, the time never goes back
    for _ in range(64):
        s = tl.samples
        tl.add(512, tl.base + s / SR, tl.base + s / SR + 0.2, tl.base + s / SR + 0.2)
    t1 = clock.time()
    assert clock.lag == pytest.approx(0.2 + 0.043) and t1 >= t
    for _ in range(64):
        s = tl.samples
        tl.add(512, tl.base + s / SR, tl.base + s / SR + 0.03, tl.base + s / SR + 0.03)
    time.sleep(0.1)
    assert clock.time() >= t1
    assert 0.243 - 0.05 * 0.5 < clock.lag < 0.243  # 0.05 s per s at most
    # a negative offset larger than the latency: the frames wait for the room (lag 0)
    c = InputClock(tl, offset=-0.5).start()
    c.time()
    assert c.lag == 0.0


def test_a_late_frames_beats_arrive_when_the_room_hears_them_not_with_their_frame():
    """Frames sent 120 ms after their song time is heard (a live input's): the beats come
    from the prediction, each once, in order, time-tagged with and arriving at the moment
    the room hears it — not 120 ms late with its frame."""
    beats = 0.3 + 0.5 * np.arange(12)
    src = GridSource(beats, 6.0)
    tl = InputTimeline(SR)
    t0 = time.time() + 0.3  # stream time 0 reached the converter then
    for _ in range(4):
        s = tl.samples
        tl.add(512, t0 + s / SR, t0 + s / SR + 0.1, t0 + s / SR + 0.1)
    clock = InputClock(tl, margin=0.02)
    rec = Record()
    with Receiver() as rx:
        osc = OscSink("127.0.0.1", rx.port, skeleton=src.skeleton)
        st = Player(src, [osc, rec], clock).run()
        got = rx.stop()
    assert st.sent > 300
    lags = np.array([f.lag for f, _ in rec.got])
    assert np.all(lags > 0.11) and np.median(lags) == pytest.approx(0.12, abs=0.01)
    wall_of_arrival = time.time() - time.perf_counter()
    msgs = [(at + wall_of_arrival, tag, params) for at, d in got
            for tag, addr, params in _walk(d) if addr == "/livedance/beat"]
    ks = [p[0] for _, _, p in msgs]
    assert ks == sorted(set(ks)) and ks[-1] == 11 and len(ks) >= 10, ks
    # all but the first of the run came from the timer (on a loaded machine one more may find
    # its frame already past the moment and go out at once: 1 run in 4 at load average 3)
    assert osc.on_time >= len(ks) - 2
    err = []
    for at, tag, (k, bib, meter, bpm, t) in msgs[1:]:
        assert meter == 4 and bpm == pytest.approx(120.0, abs=0.01)
        assert t == pytest.approx(beats[k], abs=1e-4) and bib == k % 4 + 1
        assert tag == pytest.approx(t0 + beats[k], abs=1e-3)  # the room's moment
        err.append(at - (t0 + beats[k]))
    err = np.array(err)
    # measured under load: median ~1 ms, a few ms at worst (the timer wakes 2 ms early and
    # sleeps the rest); the frames carrying them would have been 120 ms late
    assert abs(np.median(err)) < 0.005 and np.percentile(np.abs(err), 90) < 0.015, err
    assert not any(addr == "/livedance/beat" and tag is None for _, d in got
                   for tag, addr, _ in _walk(d))  # the frame bundles carry no beat


def _tag(dgram: bytes) -> float | None:
    """A bundle's time tag as a Unix time (s), or ``None`` for "immediately" or a message
    (python-osc reads "immediately" as the time it parses the packet)."""
    if not dgram.startswith(b"#bundle\x00"):
        return None
    sec, frac = struct.unpack(">II", dgram[8:16])
    return None if (sec, frac) == (0, 1) else sec - 2208988800 + frac / 4294967296.0


def _walk(dgram: bytes):
    """``(time tag or None, address, params)`` of every message of an OSC packet."""
    from pythonosc.osc_packet import OscPacket

    tag = _tag(dgram)
    for m in OscPacket(dgram).messages:
        yield tag, m.message.address, list(m.message.params)


def test_latency_offset_errors_are_one_line(capsys):
    for bad, msg in (("abc", "invalid float"), ("nan", "--latency-offset nan"),
                     ("5000", "between -1000 and 1000")):
        rc = main(["live", "--latency-offset", bad, "--duration", "1"])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and msg in err and "Traceback" not in err, err
    rc = main(["play", "nope.wav", "--latency-offset", "-1e9"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--latency-offset" in err, err


# ---------------------------------------------------------------------------------------------
# through a real sound device
# ---------------------------------------------------------------------------------------------
def _onsets(x: np.ndarray, sr: int, threshold: float = 0.15) -> np.ndarray:
    """Sample indices where ``|x|`` first rises over ``threshold`` (0.1 s apart at least)."""
    env = np.abs(x) > threshold
    on = np.flatnonzero(env[1:] & ~env[:-1]) + 1
    return on[np.concatenate([[True], np.diff(on) > 0.1 * sr])] if len(on) else on


def test_the_input_timeline_puts_each_played_click_on_its_dac_time(null_sink, monkeypatch):
    """Clicks played into the null sink and heard from its monitor: the ADC time PortAudio
    reports puts each click, heard, on the wall-clock time it was played (its DAC time)."""
    from livedance.audio.live import LiveInput, TimedPlayback

    monkeypatch.setenv("PULSE_SINK", null_sink)
    monkeypatch.setenv("PULSE_SOURCE", f"{null_sink}.monitor")
    # the clicks from 3 s on: the output's DAC reports settle over its first seconds (seen
    # drifting by 8 ms over the first 4 s; within ±0.7 ms from 3 s on, 6 runs)
    tr = click_track(bpm=120, duration=7.0, sr=44100, start=3.0)

    def capture():
        blocks = []
        with LiveInput("pulse", SR, 512) as inp:
            it = inp.blocks()
            for _ in range(15):  # the input runs before the music starts, as in a room
                blocks.append(next(it))
            with TimedPlayback(tr.y, tr.sr) as pb:
                while not pb.wait(0) and len(blocks) < 15 + 10 * SR // 512:
                    blocks.append(next(it))
        return inp, pb, blocks

    try:
        inp, pb, blocks = capture()
    except LivedanceError as exc:
        # a loaded machine's PulseAudio sometimes stalls a fresh capture stream for seconds
        # (seen once in ~20 runs, never twice in a row): the device's fault, not the timeline's
        assert "stalled" in str(exc), exc
        inp, pb, blocks = capture()
    x = np.concatenate(blocks)
    heard = inp.timeline.wall_of(_onsets(x, SR) / SR)
    sounded = pb.sounded(tr.beats)
    ok = np.ones(len(sounded), bool)
    for g in pb.gaps():  # a block the output could not fill in time sounded late
        ok &= np.abs(sounded - g) > 0.3
    assert inp.dropped == 0 and inp.timeline.reported
    assert len(heard) == len(sounded), (len(heard), len(sounded))
    err = (heard - sounded)[ok]
    # measured: within ±0.7 ms (the callbacks themselves arrived 10–25 ms after the DAC
    # time); PulseAudio's latency reports move by a few ms when a stream joins the sink
    assert len(err) >= 6 and np.median(np.abs(err)) < 0.003 and np.abs(err).max() < 0.005, err
    lat = inp.timeline.latency()
    assert 512 / SR <= lat < 0.5


PLAY = ("import json, sys; from livedance.audio.live import play_timed; "
        "print(json.dumps(play_timed(sys.argv[1], json.load(open(sys.argv[2])), nice=-10)))")


class _Arrivals:
    """A python-osc server on 127.0.0.1 recording, for every message, ``(time.time() when its
    handler ran, its bundle's time tag or None, address, params)``.  python-osc holds a
    message whose time tag lies ahead until then.  One thread for all datagrams (a thread
    each costs the machine more than the bundles: the test's own load counts)."""

    def __init__(self):
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import BlockingOSCUDPServer

        self.got: list[tuple[float, float | None, str, list]] = []
        packet = threading.local()

        class Tagged(Dispatcher):
            def call_handlers_for_packet(self, data, client_address):
                packet.tag = _tag(data)
                return super().call_handlers_for_packet(data, client_address)

        d = Tagged()

        def on(address, *params):
            self.got.append((time.time(), getattr(packet, "tag", None), address, list(params)))

        for a in ("/livedance/beat", "/livedance/figure", "/livedance/stop"):
            d.map(a, on)
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def _nearest(times: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Index of the nearest of ``ref`` (sorted) for each of ``times``."""
    k = np.clip(np.searchsorted(ref, times), 1, len(ref) - 1)
    return np.where(np.abs(times - ref[k - 1]) <= np.abs(times - ref[k]), k - 1, k)


def test_live_accents_land_on_the_sounded_beats_through_a_real_sound_device(
        tmp_path, null_sink, monkeypatch, shipped):
    """A click track played into a null sink (the DAC time of every block recorded), danced
    to by ``livedance live --device pulse`` from its monitor: the beat messages arrive at a
    python-osc server on the sounded beats, the figures are decided before they start, and
    the run stops cleanly.

    The beat's own estimate is the online tracker's, and its beats lie on its 20-ms frames:
    where they fall depends on the sub-frame phase at which the capture happened to start.
    Fed from a file offline, no device at all, this click track's beats come out between
    −2.3 and +16.8 ms of the truth over 10 phases 2 ms apart, the same for every beat of a
    run (a tune's melody moves them by ±15 ms more within a run, which is why clicks).  So
    the median is held to that range ±10 ms, |error| p95 to the issue's 30 ms, and the
    compensation's own parts strictly: each message against the time the engine meant (its
    time tag), and the same beats on their frames, uncompensated, at least 30 ms later.
    ``bench/latency.py`` prints the real figures on real music."""
    from livedance.audio.io import write_audio

    tune = click_track(bpm=120, meter=4, duration=24.0, sr=44100, start=0.5)
    write_audio(tmp_path / "tune.wav", tune.y, tune.sr)
    (tmp_path / "beats.json").write_text(json.dumps(tune.beats.tolist()))
    rx = _Arrivals()
    events = tmp_path / "run.jsonl"
    seconds = len(tune.y) / tune.sr + 1.0
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PULSE_SOURCE=f"{null_sink}.monitor", PYTHONPATH=path)
    cmd = [sys.executable, "-m", "livedance", "live", "--device", "pulse", "--style", "C",
           "--osc", f"127.0.0.1:{rx.port}", "--events", str(events), "--quiet",
           "--duration", f"{seconds:.1f}", "--fps", "30"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    player = None
    try:
        first = proc.stdout.readline()  # printed once the input is open
        assert first.startswith("livedance live: live input pulse"), first
        # the tune is played by a process of its own (a callback here would wait for the
        # GIL behind the receiver, and the output underflow)
        player = subprocess.Popen(
            [sys.executable, "-c", PLAY, str(tmp_path / "tune.wav"), str(tmp_path / "beats.json")],
            env=dict(env, PULSE_SINK=null_sink), stdout=subprocess.PIPE, text=True)
        out, err = proc.communicate(timeout=seconds + 30)
        played = json.loads(player.communicate(timeout=30)[0])
    finally:
        for p in (proc, player):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        rx.close()
    out = first + out
    # it stopped cleanly
    assert proc.returncode == 0 and "Traceback" not in err, (out, err)
    assert "danced" in out and "reported by PortAudio" in out, out
    assert any(a == "/livedance/stop" for _, _, a, _ in rx.got)

    sounded = np.array(played["sounded"], dtype=float)
    assert np.isfinite(sounded).all()
    ok = sounded >= played["started"] + 10.0  # once locked
    for g in played["gaps"]:  # the music itself had a gap there: the tracker locks afresh
        ok &= (sounded < g - 0.1) | (sounded > g + 2.0)
    if ok.sum() < 15:
        pytest.skip(f"the machine was too loaded to play the clicks without gaps (at "
                    f"{[round(g - played['started'], 1) for g in played['gaps']]} s)")
    beats = [(w, tag, p) for w, tag, a, p in rx.got if a == "/livedance/beat"]
    arrival = np.array([w for w, _, _ in beats])
    near = _nearest(arrival, sounded)
    e = arrival - sounded[near]
    mine = ok[near] & (np.abs(e) < 0.25)
    e = e[mine]
    assert mine.sum() >= 0.8 * ok.sum(), (mine.sum(), ok.sum())
    med = float(np.median(e))
    assert -0.0123 <= med <= 0.0268 and np.percentile(np.abs(e), 95) <= 0.030, \
        (med, np.round(e * 1e3, 1))
    # each message arrived when the engine meant it to (its time tag: the room's moment)
    tags = np.array([tag for _, tag, _ in beats], dtype=float)[mine]
    late = arrival[mine] - tags
    assert np.isfinite(tags).mean() > 0.9
    late = late[np.isfinite(late)]
    assert np.percentile(np.abs(late), 95) < 0.010, np.round(late * 1e3, 1)

    log = [json.loads(line) for line in events.read_text().splitlines()]
    logged = [x for x in log if x["event"] == "beat"]
    # the same beats on the frames that carry them (the event log's, uncompensated) reached
    # the sinks the input path later than the messages
    sent = [(int(p[0]), w) for (w, _, p), m in zip(beats, mine, strict=True) if m]
    later = np.array([min((x["emitted_at"] - w for x in logged if x["index"] == k),
                          key=abs, default=np.inf) for k, w in sent])
    later = later[np.abs(later) < 1.0]  # a piece counts its beats afresh: the nearest in time
    assert len(later) >= 0.8 * len(sent) and np.median(later) > 0.03, np.round(later * 1e3)
    # figures: decided (stream time) before they start, and out to the sinks before the room
    # hears their first beat
    heard = {x["index"]: x["heard_at"] for x in logged}
    bt = {x["index"]: x["t"] for x in logged}
    figs = [x for x in log if x["event"] == "figure"]
    assert len(figs) >= 2
    checked = 0
    for f in figs:
        s = f["start_beat"]
        if s in bt:
            assert f["decided_at"] < bt[s] and f["emitted_at"] < heard[s], f
            checked += 1
    assert checked >= 2
    print(f"{len(e)} beats after 10 s: arrival - sounded median {med * 1e3:+.1f} ms, |error| "
          f"p95 {np.percentile(np.abs(e), 95) * 1e3:.1f} ms; arrival - time tag p95 "
          f"{np.percentile(np.abs(late), 95) * 1e3:.1f} ms; on their frames "
          f"{np.median(later) * 1e3:.0f} ms later")
