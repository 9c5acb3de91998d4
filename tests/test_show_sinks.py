"""The show's outputs against real receivers: OSC time tags (python-osc and liblo's oscdump),
Resolume's tempo controller addresses, MIDI clock (message level and a real ALSA port), the
event log and its summary."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import subprocess
import threading
import time

import numpy as np
import pytest
from _show import GridSource, Record
from _udp import Receiver

from livedance.cli import main
from livedance.errors import LivedanceError
from livedance.frames import Event
from livedance.sinks.eventlog import EventLog, read_events, summarize
from livedance.sinks.midiclock import MidiClockSink
from livedance.sinks.osc import OscSink
from livedance.sinks.player import Player, WallClock
from livedance.sinks.resolume import RESYNC, TEMPO, ResolumeSink
from livedance.sinks.timing import NTP_EPOCH, ntp_timetag, predict


def _walk(dgram):
    """``[(timetag or None, address, params)]`` of a datagram, with python-osc."""
    from pythonosc.osc_bundle import OscBundle
    from pythonosc.osc_message import OscMessage

    if not OscBundle.dgram_is_bundle(dgram):
        m = OscMessage(dgram)
        return [(None, m.address, list(m.params))]
    b = OscBundle(dgram)
    return [(b.timestamp, m.address, list(m.params)) for m in b]


def _steady(seconds=3.0, bpm=120.0, t_first=0.1):
    return np.arange(t_first, seconds + 2.0, 60.0 / bpm)


# --------------------------------------------------------------------------------------------
# OSC
# --------------------------------------------------------------------------------------------
def test_default_osc_bundles_are_byte_for_byte_those_from_before_the_show_options():
    from test_sinks import _motion  # the frames the OSC tests have always used

    src, _, sk = _motion(n=150)
    for kw, want in [({}, "a372dcff81ba6aac7842822bd9db53f18bfd8e5a8722670d5f6dc12579efd097"),
                     ({"prefix": "/show", "joints": False},
                      "b3eaf3855a3c12784e8da2d2d155b314b1a63140ad20335bd9f769dd8cba24c6")]:
        osc = OscSink("127.0.0.1", 9, skeleton=sk, **kw)
        h = hashlib.sha256()
        for i in range(150):
            h.update(osc.pack(src.frame(i)))
        # sha256 of the 150 bundles packed by OscSink.pack before --osc-ahead existed
        assert h.hexdigest() == want


def test_ntp_time_tags_count_from_1900_with_a_32_bit_fraction():
    tag = ntp_timetag(1.5)
    assert int.from_bytes(tag[:4], "big") == NTP_EPOCH + 1
    assert int.from_bytes(tag[4:], "big") == 2 ** 31
    assert ntp_timetag(float("nan")) == b"\x00" * 7 + b"\x01"


def test_the_next_beat_and_downbeat_are_predicted_from_the_frames_beat_and_tempo():
    src = GridSource(_steady(3.0), 3.0)
    f = src.frames[int(round((0.1 + 0.5 * 5.25) * 60))]  # beat 5.25: beat 2 of its bar
    f.wall_time = 1000.0
    p = predict(f)
    assert (p.beat, p.downbeat, p.beat_in_bar) == (6, 8, 3)
    assert p.t_beat == pytest.approx(0.1 + 3.0) and p.t_downbeat == pytest.approx(0.1 + 4.0)
    assert p.wall_beat - 1000.0 == pytest.approx(p.t_beat - f.time_s)
    assert predict(GridSource(_steady(3.0), 3.0, pause_at=0.0).frames[5]) is None


def test_osc_ahead_sends_each_beat_once_early_time_tagged_with_when_it_is_heard():
    beats = _steady(3.0)
    src = GridSource(beats, 3.0)
    rec = Record()
    with Receiver() as rx:
        osc = OscSink("127.0.0.1", rx.port, skeleton=src.skeleton, ahead=0.1)
        st = Player(src, [osc, rec], WallClock(0.0)).run()
        got = rx.stop()
    assert st.sent > 150
    beat_msgs = []
    for at, d in got:
        for tag, addr, params in _walk(d):
            if addr == "/livedance/frame":
                continue
            if addr == "/livedance/beat":
                beat_msgs.append((at, tag, params))
            if addr == "/livedance/beat/next":
                beat_msgs[-1] += (params,)
    ks = [p[0] for _, _, p, _ in beat_msgs]
    assert ks == sorted(set(ks)) and len(ks) >= 5  # each beat once, in order
    # when each beat is really heard: the first frame of the player that reached it
    heard = {f.beat_start: f.wall_time - (f.time_s - f.beat_time) for f, _ in rec.got
             if f.beat_start is not None}
    wall_of_arrival = time.time() - time.perf_counter()
    early = 0
    for at, tag, (k, bib, meter, bpm, t), nxt in beat_msgs:
        assert meter == 4 and bib == k % 4 + 1 and bpm == pytest.approx(120.0, abs=0.01)
        assert t == pytest.approx(beats[k], abs=1e-4)
        if k in heard:  # the tag is the wall-clock time the beat is heard (to the frame)
            assert tag == pytest.approx(heard[k], abs=0.003)
        lead = tag - (at + wall_of_arrival)
        if k > ks[0]:  # all but the first (which started the run) arrive ~100 ms early
            assert 0.1 - 1 / 60 - 0.01 < lead < 0.1 + 0.01, (k, lead)
            early += 1
        # /beat/next: the next beat and the next downbeat, song and wall-clock times
        k1, t1, w1, kd, td, wd = nxt
        assert k1 == k + 1 and t1 == pytest.approx(t + 0.5, abs=1e-4)
        assert kd % 4 == 0 and 0 < kd - k <= 4 and td == pytest.approx(t + 0.5 * (kd - k), 1e-4)
        assert w1 - tag == pytest.approx(0.5, abs=1e-4) and isinstance(w1, float)
    assert early == osc.early and early >= len(ks) - 1
    # the frame bundles no longer carry the beat
    assert not any(addr == "/livedance/beat" and tag is not None and tag < 1e6
                   for _, d in got for tag, addr, _ in _walk(d))


def test_oscdump_another_implementation_parses_frames_and_time_tagged_beats(tmp_path):
    if shutil.which("oscdump") is None:
        pytest.skip("oscdump not installed (apt-get install liblo-tools)")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out_f = open(tmp_path / "oscdump.txt", "w")  # a file: a full pipe would stall oscdump
    dump = subprocess.Popen(["oscdump", "-L", str(port)], stdout=out_f,
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(0.4)
        beats = _steady(2.0)
        src = GridSource(beats, 2.0)
        osc = OscSink("127.0.0.1", port, skeleton=src.skeleton, ahead=0.08)
        Player(src, [osc], WallClock(0.0)).run()
        time.sleep(0.4)  # liblo dispatches a time-tagged bundle at its time
    finally:
        dump.terminate()
        _, err = dump.communicate(5)
        out_f.close()
    out = (tmp_path / "oscdump.txt").read_text()
    lines = [ln.split() for ln in out.splitlines() if ln.strip()]
    assert lines, err
    frames = [ln for ln in lines if ln[1] == "/livedance/frame"]
    assert len(frames) > 100 and all(ln[2] == "ifff" for ln in frames)
    assert {ln[1] for ln in lines} >= {"/livedance/pose", "/livedance/joint/Head",
                                      "/livedance/figure", "/livedance/stop"}
    assert all(ln[2] == "f" * 60 for ln in lines if ln[1] == "/livedance/pose")
    beat = [ln for ln in lines if ln[1] == "/livedance/beat"]
    nxt = [ln for ln in lines if ln[1] == "/livedance/beat/next"]
    assert len(beat) >= 3 and len(nxt) == len(beat)
    assert all(ln[2] == "iiiff" for ln in beat) and all(ln[2] == "ifdifd" for ln in nxt)
    for b, n in zip(beat, nxt):
        assert b[0] == n[0]  # one bundle: the same time tag
        sec, frac = (int(x, 16) for x in b[0].split("."))
        tag = sec - NTP_EPOCH + frac / 2 ** 32
        k, t = int(b[3]), float(b[7])
        assert t == pytest.approx(beats[k], abs=1e-4)
        assert int(n[3]) == k + 1 and float(n[5]) == pytest.approx(tag + 0.5, abs=1e-3)


# --------------------------------------------------------------------------------------------
# Resolume
# --------------------------------------------------------------------------------------------
def test_resolume_gets_its_normalised_tempo_on_the_beats_and_a_resync_on_each_downbeat():
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer

    got = []
    d = Dispatcher()
    d.map("/composition/tempocontroller/*",
          lambda addr, *args: got.append((time.perf_counter(), addr, args)))
    server = ThreadingOSCUDPServer(("127.0.0.1", 0), d)
    th = threading.Thread(target=server.serve_forever, daemon=True)
    th.start()
    try:
        # 120 BPM for 8 beats, then 100 BPM
        times = np.concatenate([0.1 + 0.5 * np.arange(9), 4.1 + 0.6 * np.arange(1, 12)])
        src = GridSource(times, 7.0)
        rec = Record()
        res = ResolumeSink("127.0.0.1", server.server_address[1])
        Player(src, [res, rec], WallClock(0.0)).run()
        time.sleep(0.2)
    finally:
        server.shutdown()
        server.server_close()
    tempo = [a for _, addr, a in got if addr == TEMPO]
    resync = [a for _, addr, a in got if addr == RESYNC]
    assert all(len(a) == 1 and isinstance(a[0], float) for a in tempo)
    vals = np.array([a[0] for a in tempo])
    assert np.all((0 <= vals) & (vals <= 1))
    bpms = 20 + 480 * vals  # Resolume 7: 0..1 spans 20..500 BPM
    assert np.any(np.abs(bpms - 120) < 0.01) and np.any(np.abs(bpms - 100) < 0.01)
    assert res.tempos == len(tempo) and res.tempos <= 4  # only when it changes (or refresh)
    # a press and a release per downbeat heard
    downbeats = [f for f, _ in rec.got if f.beat_start is not None and f.beat_in_bar == 1]
    assert resync == [(1,), (0,)] * len(downbeats) and len(downbeats) >= 3
    assert res.resyncs == len(downbeats)


def test_resolume_destination_errors_are_one_line(capsys, tmp_path):
    rc = main(["play", str(tmp_path / "x.wav"), "--no-audio", "--resolume", "127.0.0.1:nope"])
    err = capsys.readouterr().err
    assert rc == 2 and "--resolume" in err and err.count("\n") == 1


# --------------------------------------------------------------------------------------------
# MIDI clock
# --------------------------------------------------------------------------------------------
class _Port:
    """A port recording the monotonic time of each message, as a MIDI receiver would."""

    def __init__(self):
        self.got = []

    def send(self, msg):
        self.got.append((time.monotonic(), msg))


def test_midi_clock_sends_24_ticks_per_beat_locked_to_the_beats_with_start_and_stop():
    # 120 BPM, then 150 BPM from beat 6, beats stop (a pause) at 4.2 s
    times = np.concatenate([0.3 + 0.5 * np.arange(7), 3.3 + 0.4 * np.arange(1, 10)])
    src = GridSource(times, 5.0, pause_at=4.2)
    port = _Port()
    midi = MidiClockSink(port=port, position="song")
    rec = Record()
    Player(src, [midi, rec], WallClock(0.0)).run()
    msgs = [(t, m.type, getattr(m, "pos", None)) for t, m in port.got]
    kinds = [k for _, k, _ in msgs]
    # transport: Start just before the first downbeat's clock, Stop and the position after
    i_start = kinds.index("start")
    assert kinds[i_start + 1] == "clock" and "continue" not in kinds
    i_stop = kinds.index("stop")
    assert kinds[i_stop + 1] == "songpos" and kinds.count("stop") == 1
    clocks = [t for t, k, _ in msgs if k == "clock"]
    n_after_start = sum(1 for _, k, _ in msgs[i_start:i_stop] if k == "clock")
    assert msgs[i_stop + 1][2] == n_after_start // 6  # sixteenths since the Start
    # the clock that went out with Start is the first downbeat's after the run began
    f0 = next(f for f, _ in rec.got if f.has_beat)
    first_down = 0 if f0.beat < 1 / 48 else 4 * int(np.ceil(f0.beat / 4))
    # wall (monotonic) time each beat is heard, from the frames the player sent
    mono = time.monotonic() - time.time()
    heard = {f.beat_start: f.wall_time + mono - (f.time_s - f.beat_time) for f, _ in rec.got
             if f.beat_start is not None}
    # the tick of beat k is the (24 (k - k0))-th clock, k0 = the first beat of the run
    k0 = int(np.ceil(f0.beat * 24 - 1e-6))
    errs = []
    for k, tk in heard.items():
        n = 24 * k - k0
        if 0 <= n < len(clocks) and k > 0:
            errs.append(clocks[n] - tk)
    errs = np.array(errs)
    assert len(errs) >= 7
    # on time to a few ms (the machine is shared: a tick thread can be held up now and then)
    assert np.median(np.abs(errs)) < 0.003 and np.mean(np.abs(errs) < 0.005) >= 0.7, errs
    # 24 clocks per beat at the tempo of the moment: 20.8 ms at 120, 16.7 ms at 150
    iv = np.diff(clocks)
    assert np.median(iv[:100]) == pytest.approx(0.5 / 24, abs=0.002)
    assert np.median(iv[-60:]) == pytest.approx(0.4 / 24, abs=0.002)
    assert msgs[i_start][0] <= clocks[24 * first_down - k0] + 1e-4
    # no clocks while no beat is followed
    t_pause = next(w for f, w in rec.got if not f.has_beat and f.time_s > 4) + mono
    assert all(t < t_pause + 0.03 for t in clocks)


def test_midi_song_position_continues_mid_song_and_counts_from_each_section():
    times = 0.5 * np.arange(40)
    src = GridSource(times, 1.5, t0=9.1)  # from beat 18.2: the next downbeat is beat 20
    for position, want in (("song", ("songpos", 80)), ("section", ("start", None))):
        port = _Port()
        Player(src, [MidiClockSink(port=port, position=position)], WallClock(9.1)).run()
        kinds = [(m.type, getattr(m, "pos", None)) for _, m in port.got if m.type != "clock"]
        assert kinds[0] == want, kinds
        if position == "song":
            assert kinds[1] == ("continue", None)  # 80 sixteenths = beat 20


def test_a_real_alsa_virtual_midi_port_carries_the_clock():
    if not os.path.exists("/dev/snd/seq"):
        pytest.skip("no ALSA sequencer here (/dev/snd/seq is missing): the clock is checked "
                    "at the message level above")
    import mido

    midi = MidiClockSink("livedance-test")
    with mido.open_input("livedance-test") as inp:
        src = GridSource(_steady(2.0), 2.0)
        Player(src, [midi], WallClock(0.0)).run()
        got = list(inp.iter_pending())
    types = [m.type for m in got]
    assert types.count("clock") > 60 and "start" in types and "stop" in types


def test_midi_without_an_alsa_sequencer_is_a_one_line_error(tmp_path, capsys):
    if os.path.exists("/dev/snd/seq"):
        pytest.skip("this machine has an ALSA sequencer")
    with pytest.raises(LivedanceError, match="cannot create a virtual MIDI port.*snd/seq"):
        MidiClockSink("livedance-test")


# --------------------------------------------------------------------------------------------
# event log
# --------------------------------------------------------------------------------------------
def test_event_log_writes_one_flushed_line_per_event_and_the_summary_reads_it(tmp_path):
    path = tmp_path / "run.jsonl"
    events = {10: [Event("section", 0.1, {"index": 0, "state": "start"})],
              40: [Event("style", 0.6, {"section": 0, "style": "C", "confidence": 0.9,
                                        "verdict": "first", "danced": "C", "votes": 0}),
                   Event("figure", 0.66, {"label": "C-3", "start_beat": 4, "n_beats": 8,
                                          "decided_at": 0.66, "style": "C", "dance": 0}),
                   Event("figure", 0.66, {"label": "C-9", "start_beat": 12, "n_beats": 4,
                                          "decided_at": 1.0, "style": "C", "dance": 0})]}
    src = GridSource(_steady(3.0), 3.0, pause_at=2.5, events=events)
    log = EventLog(path, source="grid", motions={"C-3"})
    lines_seen = []

    class Peek(Record):  # reads the log while it is being written: lines are flushed
        def send(self, frame):
            if frame.events:
                lines_seen.append(len(path.read_text().splitlines()))

    Player(src, [log, Peek()], WallClock(0.0)).run()
    assert lines_seen and lines_seen[-1] >= 5
    ev, cut = read_events(path)
    assert not cut and ev[0]["event"] == "start" and ev[-1]["event"] == "end"
    kinds = [e["event"] for e in ev]
    assert kinds.count("section") == 1 and kinds.count("style") == 1
    beats = [e for e in ev if e["event"] == "beat"]
    assert [b["index"] for b in beats] == list(range(len(beats))) and len(beats) == 5
    for b in beats:
        assert b["t"] == pytest.approx(0.1 + 0.5 * b["index"], abs=1e-6)
        assert b["bpm"] == pytest.approx(120) and b["beat_in_bar"] == b["index"] % 4 + 1
        assert b["emitted_at"] > 1e9
    figs = [e for e in ev if e["event"] == "figure"]
    assert [f["source_capture"] for f in figs] == ["C-3", None]
    assert [e["music"] for e in ev if e["event"] == "gate"] == [True, False]
    text = summarize(ev)
    assert "beats: 5 (2 downbeats), tempo median 120.0 BPM" in text
    assert "figures: 2" in text and "1 without capture" in text
    assert "styles: C at 1 s (0.90)" in text
    # beat 4 at 2.1 s was decided at 0.66 s: 1.44 s; beat 12 is past the logged beats
    assert "decision margins: median 1.44 s (2.9 beats)" in text
    # a crash mid-line: the summary reads up to the last whole line
    with open(path, "a") as fh:
        fh.write('{"event":"beat","t":3.')
    ev2, cut2 = read_events(path)
    assert cut2 and len(ev2) == len(ev)
    assert "last line cut" in summarize(ev2, cut2)


def test_event_log_refuses_to_overwrite_and_bad_logs_are_one_line_errors(tmp_path, capsys):
    p = tmp_path / "e.jsonl"
    p.write_text('{"event":"start","t":0}\nnot json\n{"event":"end","t":1}\n')
    with pytest.raises(LivedanceError, match="already exists"):
        EventLog(p)
    rc = main(["events", "summary", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and f"{p}:2: not a JSON line" in err and err.count("\n") == 1
    rc = main(["events", "summary", str(tmp_path / "missing.jsonl")])
    assert rc == 2 and "no such file" in capsys.readouterr().err


def test_events_summary_command_prints_what_a_play_run_did(tmp_path, capsys, shipped):

    from livedance.audio.io import write_audio
    from livedance.audio.synth import make_tune

    t = make_tune(bpm=120, meter=4, bars=8, sr=22050, seed=5)
    write_audio(tmp_path / "t.wav", t.y, t.sr)
    log = tmp_path / "play.jsonl"
    rc = main(["play", str(tmp_path / "t.wav"), "--style", "C", "--no-audio", "--start", "4",
               "--duration", "3", "--events", str(log)])
    assert rc == 0
    capsys.readouterr()
    ev = [json.loads(x) for x in log.read_text().splitlines()]
    kinds = {e["event"] for e in ev}
    assert {"start", "style", "figure", "beat", "gate", "end"} <= kinds
    assert all(e["decided_at"] is None for e in ev if e["event"] == "figure")
    assert main(["events", "summary", str(log)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{log}: ") and "beats: 6" in out and "decided before playing" in out


@pytest.mark.parametrize("args, needle", [
    (["--osc", "127.0.0.1:9000", "--osc-ahead", "5000"], "--osc-ahead 5000"),
    (["--osc-ahead", "50"], "--osc-ahead needs --osc"),
    (["--resolume", "127.0.0.1:0"], "1..65535"),
    (["--events", "/nonexistent/dir/e.jsonl"], "does not exist"),
])
def test_bad_show_options_are_one_line_errors(tmp_path, capsys, args, needle, shipped):
    from livedance.audio.io import write_audio

    write_audio(tmp_path / "t.wav", np.zeros(22050, np.float32), 22050)
    rc = main(["play", str(tmp_path / "t.wav"), "--no-audio", *args])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1, err


@pytest.mark.parametrize("args, needle", [
    (["--control", "abc"], "--control 'abc'"),
    (["--link", "--link-follow"], "choose one"),
])
def test_bad_live_show_options_are_one_line_errors(tmp_path, capsys, args, needle, shipped):
    from livedance.audio.io import write_audio

    write_audio(tmp_path / "t.wav", np.zeros(22050, np.float32), 22050)
    rc = main(["live", str(tmp_path / "t.wav"), "--no-audio", *args])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1, err
