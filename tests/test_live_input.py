"""Live input: lazy PortAudio, a real PulseAudio null sink captured through PortAudio, replay."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import soundfile as sf

from livedance.audio.synth import click_track
from livedance.errors import LivedanceError


def test_nothing_imports_sounddevice_until_live_input_is_used():
    code = ("import sys, livedance.cli, livedance.audio.features, livedance.audio.io, "
            "livedance.audio.live; livedance.cli.build_parser(); "
            "print('sounddevice' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr


def test_missing_portaudio_gives_one_line_hint(monkeypatch):
    import livedance.audio.live as live

    monkeypatch.setitem(sys.modules, "sounddevice", None)  # import now raises ImportError
    with pytest.raises(LivedanceError, match="libportaudio2") as ei:
        live.sounddevice()
    assert "\n" not in str(ei.value)


def test_replay_as_live_paces_blocks_and_matches_the_file(tmp_path):
    from livedance.audio.io import load_audio
    from livedance.audio.live import ReplayAsLive

    tr = click_track(bpm=120, duration=1.0, sr=22050)
    sf.write(tmp_path / "c.wav", tr.y, tr.sr)
    whole, _ = load_audio(tmp_path / "c.wav")
    fast = np.concatenate(list(ReplayAsLive(tmp_path / "c.wav", 22050, 512,
                                            realtime=False).blocks()))
    np.testing.assert_array_equal(fast, whole)
    t0 = time.perf_counter()
    paced = list(ReplayAsLive(tmp_path / "c.wav", 22050, 512).blocks(duration=0.5))
    took = time.perf_counter() - t0
    assert 0.4 < took < 2.0 and sum(map(len, paced)) >= 0.5 * 22050
    with pytest.raises(LivedanceError, match="no such file"):
        ReplayAsLive(tmp_path / "missing.wav")


def test_replay_as_live_plays_a_set_with_pauses(tmp_path):
    from livedance.audio.io import load_audio
    from livedance.audio.live import ReplayAsLive

    a = click_track(bpm=120, duration=1.0, sr=22050)
    b = click_track(bpm=90, duration=0.7, sr=22050)
    sf.write(tmp_path / "a.wav", a.y, a.sr)
    sf.write(tmp_path / "b.flac", b.y, b.sr)
    src = ReplayAsLive([tmp_path / "a.wav", tmp_path / "b.flac"], 22050, 500, realtime=False,
                       pause=0.25)
    got = np.concatenate(list(src.blocks()))
    ya, _ = load_audio(tmp_path / "a.wav")
    yb, _ = load_audio(tmp_path / "b.flac")
    want = np.concatenate([ya, np.zeros(int(0.25 * 22050), np.float32), yb])
    np.testing.assert_array_equal(got, want)
    y, sr = src.audio()  # the programme to play: the same at the files' rate
    assert sr == 22050 and np.allclose(y, want, atol=1e-6)
    assert len(src.audio(duration=0.5)[0]) == 11025
    with pytest.raises(LivedanceError, match="no such file"):
        ReplayAsLive([tmp_path / "a.wav", tmp_path / "missing.wav"])
    with pytest.raises(LivedanceError, match="pause"):
        ReplayAsLive([tmp_path / "a.wav"], pause=-1)


def test_live_input_captures_a_real_pulseaudio_monitor(tmp_path, null_sink):
    from livedance.audio.live import LiveInput

    tr = click_track(bpm=120, duration=4.0, sr=44100)
    sf.write(tmp_path / "click.wav", tr.y, 44100)
    with LiveInput(device="pulse", sr=44100, block_size=512) as inp:
        player = subprocess.Popen(["paplay", f"--device={null_sink}", str(tmp_path / "click.wav")])
        try:
            blocks = list(inp.blocks(duration=3.0))
        finally:
            player.wait(timeout=10)
    y = np.concatenate(blocks)
    assert all(len(b) == 512 for b in blocks)
    assert len(y) >= 3.0 * 44100 - 512
    env = np.abs(y) > 0.2
    onsets = np.flatnonzero(env[1:] & ~env[:-1]) / 44100.0
    onsets = onsets[np.concatenate([[True], np.diff(onsets) > 0.1])]
    assert len(onsets) >= 4, "no clicks captured"
    np.testing.assert_allclose(np.median(np.diff(onsets)), 0.5, atol=0.02)  # 120 BPM
