"""The command line: --version, --help with examples, one-line errors, no overwrites."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from livedance import __version__
from livedance.cli import COMMAND_MODULES, build_parser


def run(*args, cwd=None):
    env = dict(os.environ, LIVEDANCE_DEBUG="0")
    return subprocess.run([sys.executable, "-m", "livedance", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


def test_version_and_help():
    r = run("--version")
    assert r.returncode == 0 and __version__ in r.stdout
    r = run("--help")
    assert r.returncode == 0
    for name in COMMAND_MODULES:
        assert name in r.stdout


def _leaf_parsers(parser, prefix=()):
    """Every (sub-)command parser with its argv prefix."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + (name,), sub
                yield from _leaf_parsers(sub, prefix + (name,))


def test_every_subcommand_help_has_an_example():
    leaves = list(_leaf_parsers(build_parser()))
    assert leaves
    for argv, _ in leaves:
        r = run(*argv, "--help")
        assert r.returncode == 0, argv
        assert "example:" in r.stdout and "livedance" in r.stdout.split("example:")[1], argv


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


def test_bad_inputs_give_one_line_and_exit_2(tmp_path):
    (tmp_path / "text.mp3").write_text("not audio\n" * 50)
    sf.write(tmp_path / "zero.wav", np.zeros(0, dtype=np.float32), 22050)
    (tmp_path / "song.xyz").write_bytes(b"\1" * 64)
    for name, needle in [("missing.mp3", "no such file"), ("text.mp3", "not a readable"),
                         ("zero.wav", "no audio"), ("song.xyz", "unsupported")]:
        r = run("features", str(tmp_path / name), "-o", str(tmp_path / "o.npy"))
        _one_line_error(r, name, needle)
        assert not (tmp_path / "o.npy").exists()
    r = run("features", str(tmp_path), "-o", str(tmp_path / "o.npy"))
    _one_line_error(r, "directory")


def test_debug_shows_traceback(tmp_path):
    r = run("--debug", "features", str(tmp_path / "missing.wav"), "-o", str(tmp_path / "o.npy"))
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_features_cli_writes_and_refuses_to_overwrite(tmp_path):
    from livedance.audio.synth import make_tune

    tune = make_tune(bars=2, sr=22050)
    sf.write(tmp_path / "t.wav", tune.y, tune.sr)
    out, png = tmp_path / "f.npy", tmp_path / "f.png"
    r = run("features", str(tmp_path / "t.wav"), "--kind", "cscc", "-o", str(out), "--plot",
            str(png))
    assert r.returncode == 0, r.stderr
    X = np.load(out, allow_pickle=False)
    assert X.ndim == 2 and X.shape[1] == 36 and np.isfinite(X).all()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = out.read_bytes()
    r = run("features", str(tmp_path / "t.wav"), "-o", str(out))
    _one_line_error(r, "already exists", "--force")
    assert out.read_bytes() == before  # the user's file is untouched
    r = run("features", str(tmp_path / "t.wav"), "-o", str(out), "--force")
    assert r.returncode == 0 and np.load(out).shape[1] == 39


def test_output_into_missing_directory(tmp_path):
    from livedance.audio.synth import click_track

    sf.write(tmp_path / "c.wav", click_track(duration=1.0).y, 44100)
    r = run("features", str(tmp_path / "c.wav"), "-o", str(tmp_path / "nodir" / "x.npy"))
    _one_line_error(r, "does not exist")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can read any directory")
def test_unreadable_directory(tmp_path):
    from livedance.errors import LivedanceError, check_readable_dir

    d = tmp_path / "locked"
    d.mkdir()
    d.chmod(0)
    try:
        with pytest.raises(LivedanceError, match="permission denied"):
            check_readable_dir(d)
    finally:
        d.chmod(0o755)


def test_demo_renders_a_dance_and_never_overwrites(tmp_path):
    import av

    r = run("demo", "--seconds", "3", "--size", "320x180", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    video = tmp_path / "livedance-demo.mp4"
    assert video.exists() and "livedance-demo.mp4" in r.stdout
    with av.open(str(video)) as c:
        assert c.streams.video[0].frames >= 170 and len(c.streams.audio) == 1
    r = run("demo", "--seconds", "3", "--size", "320x180", cwd=tmp_path)
    assert r.returncode == 0 and (tmp_path / "livedance-demo-1.mp4").exists()


def test_render_with_the_thesis_method_writes_video_bvh_and_json(tmp_path):
    import json

    import av

    from livedance.audio.synth import make_tune

    tune = make_tune(bpm=120, bars=10, sr=22050, seed=2)
    sf.write(tmp_path / "song.wav", tune.y, tune.sr)
    out, bvh, js = tmp_path / "d.mp4", tmp_path / "d.bvh", tmp_path / "d.json"
    r = run("render", str(tmp_path / "song.wav"), "-o", str(out), "--method", "thesis",
            "--style", "C", "--start", "4", "--duration", "3", "--size", "320x180",
            "--bvh", str(bvh), "--json", str(js), "--seed", "5")
    assert r.returncode == 0, r.stderr
    with av.open(str(out)) as c:
        assert abs(c.streams.video[0].frames - 180) <= 1 and len(c.streams.audio) == 1
    text = bvh.read_text()
    assert text.startswith("HIERARCHY") and "Frames: 180" in text
    doc = json.loads(js.read_text())
    assert doc["style"] == "C" and doc["figures"] and doc["scenario"] == "best"
    f0 = doc["figures"][0]
    assert {"label", "start_beat", "n_beats", "start_s", "end_s"} <= set(f0)
    r = run("render", str(tmp_path / "song.wav"), "-o", str(out), "--size", "320x180")
    _one_line_error(r, "already exists")
    r = run("render", str(tmp_path / "song.wav"), "-o", str(tmp_path / "x.mp4"), "--size", "3x3")
    _one_line_error(r, "--size")
