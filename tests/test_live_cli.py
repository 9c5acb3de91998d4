"""``livedance live`` end to end: a file played as live, and a real PulseAudio input."""

from __future__ import annotations

import re
import socket
import subprocess
import threading

import numpy as np
from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage

from livedance.audio.io import write_audio
from livedance.audio.synth import make_tune
from livedance.cli import main


def _osc_listener():
    """A UDP socket on a free port and a thread collecting the datagrams it receives."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # a large buffer, and the datagrams kept raw (parsed by :func:`_parse` after the run): the
    # command runs in this process and holds the GIL for long stretches on a loaded machine,
    # and a receiver that parsed as it went lost most of them
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    raw: list[bytes] = []
    stop = threading.Event()

    def loop():
        while not stop.is_set():
            try:
                raw.append(sock.recv(65536))
            except OSError:
                continue

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return sock, raw, stop, th


def _parse(raw: list[bytes]) -> list[tuple[str, list]]:
    """The messages of the datagrams, bundles unpacked: ``(address, params)``."""
    got: list[tuple[str, list]] = []

    def walk(item):
        if isinstance(item, OscBundle):
            for x in item:
                walk(x)
        else:
            got.append((item.address, list(item.params)))

    for data in raw:
        walk(OscBundle(data) if OscBundle.dgram_is_bundle(data) else OscMessage(data))
    return got


def test_live_song_streams_the_dance_over_osc_and_bvh(tmp_path, capsys, shipped):
    tune = make_tune(bpm=150, meter=4, bars=9, sr=22050, seed=4)
    write_audio(tmp_path / "t.wav", tune.y, tune.sr)
    sock, raw, stop, th = _osc_listener()
    port = sock.getsockname()[1]
    try:
        rc = main(["live", str(tmp_path / "t.wav"), "--no-audio", "--style", "C", "--fps", "30",
                   "--osc", f"127.0.0.1:{port}", "--bvh", str(tmp_path / "t.bvh")])
    finally:
        stop.set()
        th.join(2)
        sock.close()
    out = capsys.readouterr().out
    assert rc == 0, out
    m = re.search(r"(\d+) figures", out.splitlines()[-2])
    assert m and int(m.group(1)) >= 2, out
    n_bvh = int(re.search(r"Frames:\s*(\d+)", (tmp_path / "t.bvh").read_text()).group(1))
    dur = len(tune.y) / tune.sr
    assert abs(n_bvh - dur * 30) <= 2
    got = _parse(raw)
    addrs = [a for a, _ in got]
    # a loaded machine drops frames to stay on the music (the summary counts them); every
    # frame sent reaches the loopback receiver
    sent, dropped = map(int, re.search(r"(\d+) frames sent, (\d+) dropped", out).groups())
    assert sent + dropped >= n_bvh - 2, out
    assert addrs.count("/livedance/pose") == sent >= 0.3 * n_bvh, out
    figs = [p[0] for a, p in got if a == "/livedance/figure"]
    assert figs and all(f.startswith("C-") or f == "" for f in figs)
    beats = [p for a, p in got if a == "/livedance/beat"]
    assert len(beats) >= 0.7 * (dur - 4) * 150 / 60


def test_live_plays_a_set_of_songs_with_a_pause_between(tmp_path, capsys, shipped):
    for i, bpm in enumerate((160, 150)):  # 6 s each: the test runs in real time
        tune = make_tune(bpm=bpm, meter=4, bars=4, sr=22050, seed=i)
        write_audio(tmp_path / f"{i}.wav", tune.y, tune.sr)
    rc = main(["live", str(tmp_path / "0.wav"), str(tmp_path / "1.wav"), "--pause", "1.5",
               "--gap", "1", "--no-audio", "--style", "C", "--fps", "20"])
    cap = capsys.readouterr()
    assert rc == 0, cap.out
    assert "2 songs (1.5 s between)" in cap.out and "2 pieces" in cap.out, cap.out
    assert "no beat: standing" in cap.err and "the beat is back" in cap.err, cap.err


def test_live_errors_are_one_line(tmp_path, capsys):
    for argv, msg in ((["live", "--read-ahead", "2"], "needs SONG"),
                      (["live", str(tmp_path / "nope.wav")], "no such file"),
                      (["live", "--style", "Q", "--duration", "1"], "--style Q"),
                      (["live", "--osc", "nohost"], "--osc"),
                      (["live", "--gap", "0.2"], "--gap"),
                      (["live", "--recheck", "-1"], "--recheck"),
                      (["live", "--silence-db", "10"], "--silence-db"),
                      (["live", "--pause", "-2"], "--pause")):
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and msg in err, (argv, err)


def test_live_input_from_a_real_pulseaudio_source(tmp_path, null_sink, capsys, shipped):
    """The room's music: a tune played into a PulseAudio null sink, captured from its
    monitor through PortAudio, tracked and danced to."""
    tune = make_tune(bpm=120, meter=4, bars=6, sr=44100, seed=5)
    write_audio(tmp_path / "room.wav", tune.y, tune.sr)
    player = subprocess.Popen(["paplay", f"--device={null_sink}", str(tmp_path / "room.wav")])
    try:
        rc = main(["live", "--device", "pulse", "--style", "C", "--duration", "10",
                   "--fps", "30", "--bvh", str(tmp_path / "room.bvh")])
    finally:
        player.wait(timeout=20)
    out = capsys.readouterr().out
    assert rc == 0, out
    summary = out.splitlines()[-2]
    beats = int(re.search(r"(\d+) beats", summary).group(1))
    bpm = float(re.search(r"(\d+) BPM", summary).group(1))
    assert beats >= 10 and abs(bpm - 120) < 6, summary
    n = int(re.search(r"Frames:\s*(\d+)", (tmp_path / "room.bvh").read_text()).group(1))
    assert 8 * 30 <= n <= 11 * 30
    assert np.isfinite(bpm)
