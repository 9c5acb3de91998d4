"""``livedance play`` end to end: the shipped model dances a synthetic tune over real UDP."""

from __future__ import annotations

import numpy as np
import pytest
from _udp import Receiver, decode
from conftest import run_in_display

from livedance.audio.io import write_audio
from livedance.audio.synth import make_tune
from livedance.cli import main

FPS = 60.0


@pytest.fixture(scope="module")
def tune(tmp_path_factory):
    d = tmp_path_factory.mktemp("play")
    t = make_tune(bpm=120, meter=4, bars=10, sr=22050, seed=2)
    write_audio(d / "tune.wav", t.y, t.sr)
    return d / "tune.wav", t


def test_play_streams_frames_at_the_rate_and_beats_on_time(tune, model, tmp_path, capsys,
                                                          monkeypatch):
    from livedance.learn.song import analyse_song

    monkeypatch.setenv("LIVEDANCE_CACHE", str(tmp_path / "cache"))
    wav, t = tune
    with Receiver() as rx:
        rc = main(["play", str(wav), "--style", "C", "--no-audio", "--start", "2",
                   "--duration", "3", "--osc", f"127.0.0.1:{rx.port}",
                   "--bvh", str(tmp_path / "take.bvh")])
        got = rx.stop()
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "/livedance/beat" in out and "played" in out and "dropped" in out
    bundles = [(at, dict(decode(d))) for at, d in got]
    frames = [(at, d) for at, d in bundles if "/livedance/frame" in d]
    assert bundles[-1][1].keys() == {"/livedance/stop"}
    idx = np.array([d["/livedance/frame"][0] for _, d in frames])
    ft = np.array([d["/livedance/frame"][1] for _, d in frames])
    arrival = np.array([at for at, _ in frames])
    # 3 s at 60 fps from 2 s: 180 frames, each sent when due on the clock
    assert idx[0] == 0 and idx[-1] == 179 and np.all(np.diff(idx) > 0)
    assert len(idx) >= 0.9 * 180
    np.testing.assert_allclose(ft, 2.0 + idx / FPS, atol=1e-4)
    lag = (arrival - arrival[0]) - (ft - ft[0])
    assert np.abs(lag).max() < 0.05  # no drift: arrival times follow the frame times
    # beats: those of the choreography (the tracker's beats of the song) inside [2, 5) s
    song = analyse_song(wav, model, "C")
    want = song.beats[(song.beats >= 2.0 - 1e-9) & (song.beats < 5.0)]
    # the tracker's beats are the tune's within 50 ms
    assert len(want) == 6 and max(np.abs(t.beats - w).min() for w in want) < 0.05
    beats = [(d["/livedance/frame"][0], d["/livedance/frame"][1], d["/livedance/beat"])
             for _, d in frames if "/livedance/beat" in d]
    np.testing.assert_allclose([b[2][4] for b in beats], want, atol=1e-4)
    sent = set(idx.tolist())
    for i, tf, (k, bib, meter, bpm, tb) in beats:
        assert song.beats[k] == pytest.approx(tb, abs=1e-4)
        assert bib == song.beat_in_bar[k] and meter == 4 and 110 < bpm < 130
        if i - 1 in sent:  # the frame the beat fell in was not dropped: it came with it
            assert 0.0 <= tf - tb < 1.0 / FPS + 1e-4
    # figures: announced on the first frame and at each change
    figs = [d["/livedance/figure"] for _, d in frames if "/livedance/figure" in d]
    assert figs and all(f[1] == "C" for f in figs)
    # the BVH take has every frame, also any dropped for the network
    from livedance.motion.bvh import read_bvh

    assert len(read_bvh(tmp_path / "take.bvh").angles) == 180


@pytest.mark.parametrize("args, needle", [
    (["--osc", "localhost"], "expected HOST:PORT"),
    (["--osc", "127.0.0.1:port"], "not a number"),
    (["--osc", "127.0.0.1:0"], "1..65535"),
    (["--osc", "127.0.0.1:99999"], "1..65535"),
    (["--vmc", "127.0.0.1:-5"], "1..65535"),
    (["--osc", "127.0.0.1:9000", "--osc-prefix", "x"], "prefix"),
])
def test_bad_sink_arguments_are_one_line_errors(tune, args, needle, capsys):
    wav, _ = tune
    rc = main(["play", str(wav), "--no-audio", *args])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and needle in err, err
    assert err.startswith("livedance: error:")


def test_unresolvable_osc_host_is_a_one_line_error(tune, model, capsys):
    wav, _ = tune
    rc = main(["play", str(wav), "--no-audio", "--osc", "no-such-host.invalid:9000"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "cannot resolve host" in err, err


_WINDOW_SCRIPT = r"""
import json, sys
import numpy as np
import pygame
sys.path.insert(0, sys.argv[1])
from test_sinks import _motion
from livedance.sinks.player import Player
from livedance.sinks.window import WindowSink
src, m, sk = _motion(n=30, t0=0.0)
win = WindowSink(sk, size=(320, 240))
st = Player(src, [win]).run()
out = {"sent": st.sent, "dropped": st.dropped, "stopped": st.stopped}
win2 = WindowSink(sk, size=(320, 240))
class Quit:  # closes the window at frame 10, as the user would (later if a loaded
    every_frame = False  # machine skipped it)
    posted = shown = None
    def __enter__(self): return self
    def __exit__(self, *e): pass
    def send(self, f):
        if Quit.posted is None and f.index >= 10:
            Quit.posted = f.index
            pygame.event.post(pygame.event.Event(pygame.QUIT))
        elif Quit.posted is None:
            Quit.shown = f.index
st = Player(src, [Quit(), win2]).run()
out.update(stopped2=st.stopped, last2=st.last, shown2=Quit.shown)
print(json.dumps(out))
"""


def test_window_sink_shows_frames_and_closing_it_stops_playback(tmp_path):
    import os
    from pathlib import Path

    tests = Path(__file__).resolve().parent
    env = dict(os.environ, PYTHONPATH=str(tests.parent), PYGAME_HIDE_SUPPORT_PROMPT="1")
    res = run_in_display(_WINDOW_SCRIPT, [str(tests)], env)
    assert res.returncode == 0, res.stderr
    import json

    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert info["stopped"] == "end" and info["sent"] + info["dropped"] == 30
    assert info["sent"] > 5
    # the quit arrives at frame 10: that frame is not shown, playback ends on the one before
    assert info["stopped2"] == "sink" and info["last2"] == info["shown2"] >= 5, info


def test_play_with_the_audio_on_a_real_output_device(tune, model, tmp_path, capsys):
    """The song through PortAudio (a PulseAudio sink): frames follow the playback clock."""
    from test_sinks import _pulse_output

    _pulse_output()
    wav, _ = tune
    with Receiver() as rx:
        rc = main(["play", str(wav), "--style", "C", "--device", "pulse", "--start", "2",
                   "--duration", "1", "--osc", f"127.0.0.1:{rx.port}"])
        got = rx.stop()
    out = capsys.readouterr().out
    assert rc == 0 and "with the audio" in out, out
    idx = [d["/livedance/frame"][0] for d in (dict(decode(g)) for _, g in got)
           if "/livedance/frame" in d]
    assert idx[-1] == 59 and len(idx) >= 50 and all(b > a for a, b in zip(idx, idx[1:]))


def test_ctrl_c_stops_play_cleanly_and_keeps_the_take(tune, model, tmp_path):
    """SIGINT to a running ``livedance play``: exit 130 (128 + SIGINT), "interrupted", a
    complete BVH of the frames played and no temporary file left."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from livedance.motion.bvh import read_bvh

    wav, _ = tune
    take = tmp_path / "take.bvh"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    with Receiver() as rx:
        p = subprocess.Popen([sys.executable, "-m", "livedance", "play", str(wav), "--style", "C",
                              "--no-audio", "--start", "2", "--osc", f"127.0.0.1:{rx.port}",
                              "--bvh", str(take)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        try:
            t0 = time.time()
            while len(rx.got) < 30 and time.time() - t0 < 120 and p.poll() is None:
                time.sleep(0.05)
            assert len(rx.got) >= 30, "play sent nothing"
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
        got = rx.stop()
    assert p.returncode == 130, err
    assert "(interrupted)" in out and "Traceback" not in err
    n = read_bvh(take).angles.shape[0]
    sent = [dict(decode(g)) for _, g in got]
    last = max(d["/livedance/frame"][0] for d in sent if "/livedance/frame" in d)
    assert n == last + 1 and n < 17 * 60  # every frame up to the last one played, not the song
    assert "/livedance/stop" in sent[-1]
    assert sorted(q.name for q in tmp_path.iterdir()) == ["take.bvh"]
