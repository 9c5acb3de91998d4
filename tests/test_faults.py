"""Nothing lost, whatever happens (issue 14, docs/faults.md).

First one test per fault (signals, damaged caches, cut files, clashing outputs, failed sends,
Ctrl-C in a pool worker, a full disk, a tampered model and the smaller ones), then the sweep:
every command × every input class, each case asserting one line, the exit code, no traceback,
nothing overwritten and nothing left behind.  The signal, pipe, network and disk cases run real
subprocesses with real signals, a real closed pipe, a private network namespace without routes
(``unshare -rn``) and a 256-kB tmpfs (``unshare -rm``); they skip with the reason where the
machine cannot make those.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from _faults_kit import (
    DEFAULT_MODEL,
    FORMATS,
    build,
    cli,
    copy_into,
    cut,
    dead_pid,
    edited_model,
    env,
    leftovers,
    make_board_videos,
    make_capture_take,
    make_corpus,
    messages,
    snapshot,
)
from _udp import Receiver

from livedance.audio.io import load_audio, stream_audio
from livedance.audio.synth import click_track, make_tune
from livedance.cli import COMMANDS, build_parser, main
from livedance.corpus import cache, load_corpus
from livedance.errors import LivedanceError, LivedanceWarning
from livedance.learn.features import song_features
from livedance.learn.modelfile import load_model


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    return build(tmp_path_factory.mktemp("kit"))


@pytest.fixture(autouse=True)
def _own_cache(kit, monkeypatch):
    monkeypatch.setenv("LIVEDANCE_CACHE", str(kit.cache))
    monkeypatch.delenv("LIVEDANCE_STRICT", raising=False)


def _one_error(rc, err, *needles, code=2):
    msg = messages(err)
    assert rc == code, (rc, err)
    assert "Traceback" not in err
    assert len(msg) == 1 and "error" in msg[0], err
    for n in needles:
        assert n in msg[0], (n, msg[0])
    return msg[0]


def _bvh_rows(path: Path) -> tuple[int, int]:
    """(the count the header says, the frame rows there are) of a BVH file."""
    text = path.read_text()
    head, _, rows = text.partition("Frame Time:")
    count = int(head.rsplit("Frames:", 1)[1])
    return count, len([r for r in rows.splitlines()[1:] if r.strip()])


# ============================================================================================
# 1. signals: SIGTERM and SIGHUP stop like Ctrl-C, exit 128 + signal, nothing lost
# ============================================================================================
def _handlers_ready(pid: int, sig: int) -> bool:
    """Whether process ``pid`` catches ``sig`` (livedance's handler is installed)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


def _stop_when(p: subprocess.Popen, ready, sig: int, timeout: float = 240.0) -> float:
    """Send ``sig`` to ``p`` once its handler is installed and ``ready()`` holds; returns the
    time it was sent."""
    t0 = time.time()
    while time.time() - t0 < timeout and p.poll() is None:
        caught = signal.SIGTERM if sig == signal.SIGKILL else sig  # SIGKILL is never caught
        if _handlers_ready(p.pid, caught) and ready():
            break
        time.sleep(0.05)
    assert p.poll() is None, f"finished before the signal: {p.communicate()}"
    p.send_signal(sig)
    return time.time()


def _popen(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "livedance", *map(str, args)], env=env(**kw),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig,command", [(signal.SIGTERM, "live"), (signal.SIGHUP, "play")])
def test_sigterm_and_sighup_keep_the_take_with_its_frame_count(kit, tmp_path, sig, command):
    take = tmp_path / "take.bvh"
    args = [command, kit.song, "--no-audio", "--style", "C", "--bvh", take]
    if command == "live":
        args += ["--quiet", "--duration", "20"]
    p = _popen(args)
    try:
        _stop_when(p, lambda: any(tmp_path.glob(".take.bvh.rec-*")) and time.sleep(1.0) is None,
                   sig)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + sig, err
    assert messages(err) == [f"livedance: interrupted ({signal.Signals(sig).name})"], err
    count, rows = _bvh_rows(take)
    assert count == rows > 0, (count, rows)  # was: "Frames: 0" over the rows, in a .rec file
    assert f"{take}: {count} frames" in out
    assert sorted(q.name for q in tmp_path.iterdir()) == ["take.bvh"]


def test_sigterm_to_render_removes_its_temporary_video(kit, tmp_path):
    out = tmp_path / "v.mp4"
    p = _popen(["render", kit.song, "-o", out, "--size", "320x180", "--style", "C"])
    try:
        _stop_when(p, lambda: any(tmp_path.glob(".v.tmp-*")), signal.SIGTERM)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143 and messages(err) == ["livedance: interrupted (SIGTERM)"], err
    assert list(tmp_path.iterdir()) == []  # was: .v.tmp-<pid>.mp4 left behind


def _children(pid: int) -> set[int]:
    try:
        return {int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()}
    except OSError:
        return set()


def _running(pids) -> list[int]:
    alive = []
    for c in pids:
        try:
            state = Path(f"/proc/{c}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(c)
    return alive


@pytest.mark.parametrize("group", [False, True], ids=["sigterm-to-train", "ctrl-c-to-the-group"])
def test_train_stops_its_workers_at_once_with_one_line(kit, tmp_path, group):
    """SIGTERM to ``train`` (systemd, kill) or Ctrl-C to its process group, while its pool
    workers fit: one line, exit 128+signal within seconds, no worker left running, no model
    file and no temporary file.  Before, SIGTERM left both workers running for ever (and the
    parent's pipes open), and Ctrl-C waited for the running fit."""
    corpus = shutil.copytree(kit.corpus, tmp_path / "corpus")
    out = tmp_path / "m.ldm"
    p = subprocess.Popen([sys.executable, "-m", "livedance", "train", corpus, "-o", out,
                          "--jobs", "2"], env=env(LIVEDANCE_CACHE=tmp_path / "cache"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    sig = signal.SIGINT if group else signal.SIGTERM
    workers: set[int] = set()
    try:
        t0 = time.time()
        while time.time() - t0 < 240 and p.poll() is None and len(_children(p.pid)) < 2:
            time.sleep(0.02)
        workers = _children(p.pid)
        assert len(workers) >= 2, "train started no pool"
        time.sleep(0.5)
        sent = time.time()
        if group:
            os.killpg(p.pid, sig)
        else:
            p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        took = time.time() - sent
    finally:
        for c in _running(workers) + ([p.pid] if p.poll() is None else []):
            os.kill(c, signal.SIGKILL)
    time.sleep(0.3)
    assert p.returncode == 128 + sig, err
    assert messages(err) == [f"livedance: interrupted ({signal.Signals(sig).name})"], err
    assert "Traceback" not in err
    assert _running(workers) == [], "pool workers left running"
    assert took < 8.0, took
    assert not out.exists() and leftovers(tmp_path) == []
    assert not [q for q in (tmp_path / "cache").rglob(".*")]  # no half-written cache entry


def test_a_partial_file_left_by_kill_9_is_named_on_the_next_run(kit, tmp_path, capsys):
    take = tmp_path / "take.bvh"
    p = _popen(["play", kit.song, "--no-audio", "--style", "C", "--bvh", take])
    try:
        _stop_when(p, lambda: any(tmp_path.glob(".take.bvh.rec-*")), signal.SIGKILL)
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    (stale,) = tmp_path.glob(".take.bvh.rec-*")
    kept = stale.read_bytes()
    rc = main(["play", str(kit.song), "--no-audio", "--style", "C", "--duration", "0.5",
               "--bvh", str(take)])
    err = capsys.readouterr().err
    assert rc == 0
    (line,) = messages(err)
    assert stale.name in line and f"process {p.pid} is gone" in line and "warning" in line
    assert stale.read_bytes() == kept  # named, neither deleted nor silently kept
    pid = dead_pid()  # the same for an atomic write's temporary file
    (tmp_path / f".f.npy.tmp-{pid}").write_bytes(b"half")
    assert main(["features", str(kit.song), "-o", str(tmp_path / "f.npy")]) == 0
    (line,) = messages(capsys.readouterr().err)
    assert f".f.npy.tmp-{pid}" in line


# ============================================================================================
# 2. damaged cache entries are recomputed with one warning naming them
# ============================================================================================
DAMAGE = {
    "truncated": lambda b: b[: len(b) // 2],
    "bit-flipped": lambda b: b[:len(b) // 2] + bytes([b[len(b) // 2] ^ 0x10]) + b[len(b) // 2 + 1:],
    "zero-length": lambda b: b"",
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_solved_capture_is_recomputed_with_one_warning(kit, tmp_path, damage):
    c = tmp_path / "cache"
    root = shutil.copytree(kit.corpus, tmp_path / "corpus")
    first = load_corpus(root, progress=False, cache_path=c)
    (entry,) = c.glob("solved-*.npz")
    entry.write_bytes(DAMAGE[damage](entry.read_bytes()))
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        again = load_corpus(root, progress=False, cache_path=c)
    ours = [w for w in got if issubclass(w.category, LivedanceWarning)]
    assert len(ours) == 1 and entry.name in str(ours[0].message), [str(w.message) for w in got]
    assert "damaged cache entry" in str(ours[0].message)
    np.testing.assert_allclose(again.takes["X-c"][0].angles, first.takes["X-c"][0].angles)
    z = np.load(entry)  # written afresh
    assert "angles" in z.files


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_feature_entry_is_recomputed_with_one_warning(kit, tmp_path, monkeypatch,
                                                                 damage):
    monkeypatch.setenv("LIVEDANCE_CACHE", str(tmp_path / "cache"))
    song = copy_into(kit, tmp_path, "song")["song"]
    first = song_features(song, ("mfcc",))
    (entry,) = (tmp_path / "cache" / "features").glob("mfcc-*.npz")
    entry.write_bytes(DAMAGE[damage](entry.read_bytes()))
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        again = song_features(song, ("mfcc",))
    assert [str(w.message) for w in got if "damaged cache entry" in str(w.message)
            and entry.name in str(w.message)] and len(got) == 1, [str(w.message) for w in got]
    np.testing.assert_array_equal(again["mfcc"], first["mfcc"])


@pytest.mark.parametrize("command", ["corpus info", "choreograph"])
def test_commands_go_on_over_a_damaged_cache_with_one_warning(kit, tmp_path, command, capsys,
                                                             monkeypatch):
    c = tmp_path / "cache"
    monkeypatch.setenv("LIVEDANCE_CACHE", str(c))
    root = shutil.copytree(kit.corpus, tmp_path / "corpus")
    song = copy_into(kit, tmp_path, "song")["song"]
    argv = ["corpus", "info", str(root)] if command == "corpus info" else \
        ["choreograph", str(song), "--style", "C"]
    assert main(argv) == 0
    capsys.readouterr()
    (entry,) = [e for e in c.rglob("*.npz")][:1]
    entry.write_bytes(DAMAGE["truncated"](entry.read_bytes()))
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert len(messages(err)) == 1 and entry.name in err and "Traceback" not in err, err


def test_livedance_cache_off_writes_no_cache_anywhere(kit, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("LIVEDANCE_CACHE", "off")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    root = shutil.copytree(kit.corpus, tmp_path / "corpus")
    song_features(root / "music" / "s0.wav", ("mfcc",))
    load_corpus(root, progress=False)
    assert main(["corpus", "info", str(root)]) == 0
    assert sorted(q.name for q in tmp_path.iterdir()) == ["corpus", "home"]  # no ./off
    assert list((tmp_path / "home").iterdir()) == []


@pytest.mark.parametrize("home", ["/nonexistent-home-of-livedance", ""])
def test_a_missing_home_means_no_cache_with_a_note(kit, tmp_path, monkeypatch, home):
    monkeypatch.delenv("LIVEDANCE_CACHE")
    monkeypatch.setenv("HOME", home)
    monkeypatch.setattr(cache, "_noted", set())
    root = shutil.copytree(kit.corpus, tmp_path / "corpus")
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        load_corpus(root, progress=False)
        song_features(root / "music" / "s0.wav", ("mfcc",))
    notes = [str(w.message) for w in got if "no home directory" in str(w.message)]
    assert len(notes) == 1 and "LIVEDANCE_CACHE" in notes[0]
    assert not Path(home or "/nonexistent").exists()
    assert cache.cache_root() is None


def test_the_cache_setting_is_documented_in_one_place():
    docs = {p.name: p.read_text() for p in (Path(__file__).parents[1] / "docs").glob("*.md")}
    defining = [n for n, t in docs.items() if "LIVEDANCE_CACHE=off" in t and "HOME" in t]
    assert defining == ["faults.md"], defining
    assert all("faults.md" in t for n, t in docs.items() if "LIVEDANCE_CACHE" in t
               and n != "faults.md")


# ============================================================================================
# 3. cut files: one rule in every format; --strict refuses; in a set the next song plays
# ============================================================================================
@pytest.mark.parametrize("ext", list(FORMATS))
def test_a_cut_file_decodes_what_is_there_with_one_warning_in_every_format(kit, ext):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        y, sr = load_audio(kit.cut[ext])
        blocks = list(stream_audio(kit.cut[ext], 22050, 1024))
    msgs = [str(w.message) for w in got if issubclass(w.category, LivedanceWarning)]
    assert len(msgs) == 1 and str(kit.cut[ext]) in msgs[0] and "cut short" in msgs[0], msgs
    kept = float(msgs[0].split("cut short: ")[1].split(" s")[0])
    assert 0.3 * kit.seconds < len(y) / sr < 0.8 * kit.seconds
    assert abs(kept - len(y) / sr) < 0.1  # the seconds named are the seconds kept
    assert abs(sum(map(len, blocks)) / 22050 - len(y) / sr) < 0.15
    whole, _ = load_audio(kit.full[ext])  # an intact file: no warning, all of it
    assert abs(len(whole) / sr - kit.seconds) < 0.1


@pytest.mark.parametrize("ext", list(FORMATS))
def test_strict_refuses_a_cut_file(kit, ext, monkeypatch):
    monkeypatch.setenv("LIVEDANCE_STRICT", "1")
    with pytest.raises(LivedanceError, match="cut short.*--strict"):
        load_audio(kit.cut[ext])
    load_audio(kit.full[ext])


@pytest.mark.shared
def test_the_cut_corpus_mp3_is_used_by_beats_with_one_warning(shared_data, tmp_path):
    t7 = shared_data / "choreonet" / "music" / "T" / "7.mp3"
    if not t7.exists():
        pytest.skip(f"{t7} not in the shared data")
    r = cli("beats", t7, "-o", tmp_path / "t7.beats")
    assert r.returncode == 0, r.stderr  # was: refused with exit 2 while train used it
    (w,) = [m for m in messages(r.stderr) if "warning" in m]
    assert "7.mp3: cut short: 96." in w
    assert (tmp_path / "t7.beats").read_text().count("\n") > 100
    r = cli("--strict", "beats", t7)
    assert r.returncode == 2 and "--strict" in r.stderr


def test_in_a_set_a_cut_song_plays_as_far_as_it_goes_and_the_next_one_plays(kit, tmp_path,
                                                                            capsys):
    a = copy_into(kit, tmp_path, "cut.mp3")["cut.mp3"]
    b = tmp_path / "b.wav"
    sf.write(b, make_tune(bpm=120, bars=4, sr=22050, seed=8).y, 22050)
    take = tmp_path / "set.bvh"
    rc = main(["live", str(a), str(b), "--no-audio", "--style", "C", "--pause", "2", "--fps",
               "30", "--quiet", "--bvh", str(take)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    (w,) = messages(err)
    assert "cut.mp3: cut short" in w
    count, rows = _bvh_rows(take)
    cut_s = float(w.split("cut short: ")[1].split(" s")[0])
    assert count == rows and count >= 30 * (cut_s + 2 + 7.5)  # both songs and the pause


# ============================================================================================
# 4. outputs that clash with each other or with an input: refused before any work
# ============================================================================================
@pytest.mark.parametrize("argv,needle", [
    (["features", "{song}", "-o", "{d}/same.out", "--plot", "{d}/same.out"], "same file"),
    (["render", "{song}", "-o", "{d}/r.mp4", "--bvh", "{d}/s.out", "--json", "{d}/s.out"],
     "same file"),
    (["beats", "{song}", "-o", "{song}", "--force"], "is the input"),
])
def test_clashing_outputs_are_refused_naming_both(kit, tmp_path, capsys, argv, needle):
    song = copy_into(kit, tmp_path, "song")["song"]
    before = snapshot(tmp_path)
    t0 = time.time()
    rc = main([a.format(song=song, d=tmp_path) for a in argv])
    line = _one_error(rc, capsys.readouterr().err, needle)
    assert line.count(str(tmp_path)) == 2  # both paths named
    assert snapshot(tmp_path) == before and time.time() - t0 < 2.0  # before any work


# ============================================================================================
# 5. failed sends are said once, counted per sink; nothing deliverable is an error
# ============================================================================================
def _unshare(flags: str) -> None:
    if not shutil.which("unshare") or subprocess.run(
            ["unshare", flags, "true"], capture_output=True).returncode != 0:
        pytest.skip(f"cannot make a private namespace here (unshare {flags})")


def _isolated(flags: str, *args, setup: str = "", timeout: float = 300, **kw):
    """``livedance ARGS`` in private namespaces (``-rn``: no network; ``-rm``: own mounts)."""
    cmd = " ".join(f"'{a}'" for a in [sys.executable, "-m", "livedance", *map(str, args)])
    return subprocess.run(["unshare", flags, "sh", "-c", f"{setup}exec {cmd}"], env=env(**kw),
                          capture_output=True, text=True, timeout=timeout)


def test_failed_sends_are_reported_once_and_counted_per_sink(kit, tmp_path):
    _unshare("-rn")
    take = tmp_path / "t.bvh"
    r = _isolated("-rn", "play", kit.song, "--no-audio", "--style", "C", "--duration", "2",
                  "--osc", "127.0.0.1:9000", "--bvh", take)
    assert r.returncode == 0, r.stderr
    (w,) = messages(r.stderr)
    assert "OSC 127.0.0.1:9000" in w and "sends fail" in w and "unreachable" in w, w
    line = [ln for ln in r.stdout.splitlines() if "sends failed" in ln]
    assert line and line[0].startswith("OSC 127.0.0.1:9000 /livedance:"), r.stdout
    n = int(line[0].split(": ")[1].split(" of ")[0])
    assert n >= 110  # every bundle of 2 s at 60 fps failed, and is counted
    assert _bvh_rows(take)[0] >= 110  # the show went on for the recorder


def test_nothing_deliverable_at_all_is_an_error(kit, tmp_path):
    _unshare("-rn")
    r = _isolated("-rn", "play", kit.song, "--no-audio", "--style", "C", "--osc",
                  "127.0.0.1:9000", "--vmc", "127.0.0.1")
    msgs = messages(r.stderr)
    assert r.returncode == 2 and "nothing can be delivered" in msgs[-1], r.stderr
    assert "OSC 127.0.0.1:9000" in msgs[-1] and "VMC 127.0.0.1:39539" in msgs[-1]
    assert len([m for m in msgs if "error" in m]) == 1 and "Traceback" not in r.stderr


# ============================================================================================
# 6. disk full: the message names the file; a recorder that fails stops alone
# ============================================================================================
def _tmpfs(d: Path, kb: int) -> str:
    _unshare("-rm")
    d.mkdir(exist_ok=True)
    probe = subprocess.run(["unshare", "-rm", "sh", "-c",
                            f"mount -t tmpfs -o size={kb}k tmpfs '{d}'"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("cannot mount a tmpfs in a private mount namespace here")
    return f"mount -t tmpfs -o size={kb}k tmpfs '{d}' && "


def test_a_full_disk_is_one_line_naming_the_file(kit, tmp_path):
    full = tmp_path / "full"
    setup = _tmpfs(full, 64)
    r = _isolated("-rm", "features", kit.song, "-o", full / "f.npy", setup=setup)
    _one_error(r.returncode, r.stderr, f"{full}/f.npy", "No space left on device")


def test_a_bvh_recorder_on_a_full_disk_stops_alone_and_the_osc_goes_on(kit, tmp_path):
    full = tmp_path / "full"
    setup = _tmpfs(full, 48)
    with Receiver() as rx:
        r = _isolated("-rm", "play", kit.song, "--no-audio", "--style", "C", "--duration", "4",
                      "--osc", f"127.0.0.1:{rx.port}", "--bvh", full / "t.bvh", setup=setup)
        got = rx.stop()
    msgs = messages(r.stderr)
    assert "Traceback" not in r.stderr
    stopped = [m for m in msgs if "recording stopped" in m]
    assert len(stopped) == 1 and f"{full}/t.bvh" in stopped[0] and "No space" in stopped[0]
    assert "played 2" in r.stdout and "frames" in r.stdout  # the show went on to the end
    assert len(got) >= 200  # OSC got the whole 4 s
    # the take could not be finished on the full disk: one line, exit 2, nothing left there
    assert r.returncode == 2 and any("t.bvh: cannot write" in m for m in msgs), r.stderr


def test_write_errors_name_the_file(tmp_path):
    from livedance.errors import atomic_output, atomic_write_bytes

    class Full(OSError):
        pass

    out = tmp_path / "x.png"
    with pytest.raises(LivedanceError, match=r"x\.png: cannot write it \(No space"):
        with atomic_output(out):
            raise OSError(28, "No space left on device")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(LivedanceError, match="nodir/y.bin: cannot write"):
        atomic_write_bytes(tmp_path / "nodir" / "y.bin", b"1")


# ============================================================================================
# 9. the model checksum covers the metadata; every field is validated
# ============================================================================================
def test_an_edited_model_field_is_refused_naming_the_field(kit, capsys):
    with pytest.raises(LivedanceError, match=r"meters\.ldm: invalid model file \(field "
                                             r"meters\.C: must be an integer from 2 to 12, "
                                             r"got 0\)"):
        load_model(kit.bad_model)
    with pytest.raises(LivedanceError, match="checksum mismatch"):
        load_model(kit.tampered_model)  # a plausible edit: the checksum catches it


@pytest.mark.parametrize("field,value,needle", [
    ("style.n_states", "3", "style.n_states: must be an integer"),
    ("style.styles", [], "style.styles: must not be empty"),
    ("c.order", 7, "c.order: must be an integer from 2 to 3"),
    ("config.pool", -1, "config.pool"),
    ("positions.4", [0, 9], "positions.4[1]"),
    ("hd.n_states", [1], "hd.n_states: has 1 entries"),
    ("style.segment_s", float("nan"), "style.segment_s"),
])
def test_every_model_field_is_checked(kit, tmp_path, field, value, needle):
    def edit(m):
        *path, last = field.split(".")
        d = m
        for p in path:
            d = d[p]
        d[last] = value

    bad = edited_model(DEFAULT_MODEL, tmp_path / "m.ldm", edit)
    with pytest.raises(LivedanceError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        load_model(bad)


# ============================================================================================
# 10. the smaller ones
# ============================================================================================
def test_a_one_sample_file_with_a_plot_gives_one_line(tmp_path, capsys):
    sf.write(tmp_path / "one.wav", np.full(1, 0.1, np.float32), 22050)
    rc = main(["features", str(tmp_path / "one.wav"), "-o", str(tmp_path / "o.npy"), "--plot",
               str(tmp_path / "o.png")])
    _one_error(rc, capsys.readouterr().err, "one.wav", "shorter than one analysis frame")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["one.wav"]
    rc = main(["beats", str(tmp_path / "one.wav"), "--plot", str(tmp_path / "b.png")])
    err = capsys.readouterr().err
    assert rc == 0 and messages(err) == [] and "warning" not in err, err


@pytest.mark.parametrize("sr,needle", [("0", "--sr 0: must be between 8000 and 192000 Hz"),
                                       ("100", "--sr 100"), ("9000", "--sr 9000: CSCC needs")])
def test_a_bad_sample_rate_names_the_option(tmp_path, capsys, sr, needle):
    kind = "cscc" if sr == "9000" else "mfcc"
    rc = main(["features", str(tmp_path / "missing.wav"), "-o", str(tmp_path / "o.npy"),
               "--sr", sr, "--kind", kind])
    _one_error(rc, capsys.readouterr().err, needle)


@pytest.mark.parametrize("what", ["fifo", "/dev/zero"])
def test_a_fifo_and_a_device_are_not_called_empty(tmp_path, capsys, what):
    if what == "fifo":
        path = tmp_path / "pipe.wav"
        os.mkfifo(path)
    else:
        path = Path("/dev/zero")
    rc = main(["beats", str(path)])
    _one_error(rc, capsys.readouterr().err, str(path),
               "named pipe" if what == "fifo" else "character device")


@pytest.mark.parametrize("argv", [["beats", "{song}"], ["choreograph", "{song}", "--style", "C"],
                                  ["corpus", "info", "{corpus}", "--json"]])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(kit, argv):
    args = [a.format(song=kit.song, corpus=kit.corpus) for a in argv]
    p = subprocess.Popen(f"'{sys.executable}' -m livedance " + " ".join(f"'{a}'" for a in args)
                         + " | true; echo ${PIPESTATUS[0]} >&2", shell=True,
                         executable="/bin/bash", env=env(LIVEDANCE_CACHE=kit.cache),
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    _, err = p.communicate(timeout=300)
    assert err.strip().splitlines()[-1] == "141", err  # as a Unix tool killed by SIGPIPE
    assert "Broken pipe" not in err and "Traceback" not in err and "error" not in err, err


def test_vmc_takes_a_bare_ipv6_address(capsys):
    from livedance.cli.common import parse_sinks

    class A:
        osc, vmc = [], ["::1", "[::1]:4000", "localhost"]

    assert parse_sinks(A)[1] == [("::1", 39539), ("::1", 4000), ("localhost", 39539)]
    A.osc = ["::1"]
    with pytest.raises(LivedanceError, match=r"IPv6 address needs brackets"):
        parse_sinks(A)


def test_a_newline_in_a_file_name_stays_on_one_line(tmp_path, capsys):
    p = tmp_path / "two\nlines.wav"
    p.write_bytes(b"")
    rc = main(["features", str(p), "-o", str(tmp_path / "o.npy")])
    line = _one_error(rc, capsys.readouterr().err, "file is empty")
    assert "two\\nlines.wav" in line


@pytest.mark.parametrize("argv,needle", [
    (["classify", "{missing}", "--windows", "0"], "--windows 0"),
    (["train", "{missing}", "-o", "{d}/m.ldm", "--jobs", "0"], "--jobs 0"),
    (["evaluate", "{missing}", "--jobs", "0"], "--jobs 0"),
    (["beats", "{song}", "--online", "--block", "0"], "--block"),
    (["live", "{missing}", "--block", "0"], "--block"),
])
def test_options_are_checked_before_any_work(kit, tmp_path, capsys, argv, needle):
    t0 = time.time()
    rc = main([a.format(missing=tmp_path / "missing", d=tmp_path, song=kit.song) for a in argv])
    _one_error(rc, capsys.readouterr().err, needle)
    assert time.time() - t0 < 2.0 and list(tmp_path.iterdir()) == []


def test_live_says_how_long_it_danced_from_the_frames_played(kit, tmp_path, capsys):
    take = tmp_path / "t.bvh"
    rc = main(["live", str(kit.song), "--no-audio", "--style", "C", "--fps", "30", "--quiet",
               "--bvh", str(take)])
    out = capsys.readouterr().out
    assert rc == 0
    line = [ln for ln in out.splitlines() if ln.startswith("danced")][0]
    danced = float(line.split()[1])
    played = int(line.split("; ")[-1].split()[0]) + int(line.split(", ")[-1].split()[0])
    assert abs(danced - played / 30) < 0.05, line  # was: the engine's clock, 4 s ahead
    assert _bvh_rows(take)[0] >= played


@pytest.mark.parametrize("kind", ["white", "click30", "click300", "tune"])
def test_beats_notes_a_tempo_that_is_not_a_steady_pulse(tmp_path, capsys, kind):
    sr = 22050
    if kind == "white":
        y = np.random.default_rng(0).standard_normal(sr * 12).astype(np.float32) * 0.1
    elif kind == "tune":
        y = make_tune(bpm=120, bars=6, sr=sr).y
    else:
        y = click_track(bpm=int(kind[5:]), duration=20, sr=sr).y
    sf.write(tmp_path / "x.wav", y, sr)
    assert main(["beats", str(tmp_path / "x.wav")]) == 0
    notes = [ln for ln in capsys.readouterr().err.splitlines() if ": note: " in ln]
    if kind == "tune":
        assert notes == []
    else:
        assert len(notes) == 1, notes
        assert notes[0].startswith(f"{tmp_path / 'x.wav'}: note: ")
        assert ("faster than the tracker" if kind == "click300"
                else "does not sound like music with a beat") in notes[0]


def test_help_lists_every_command_without_importing_them():
    code = ("import sys; from livedance.cli import main; main(['--help']); "
            "print(sorted(m for m in sys.modules if m.startswith('livedance.cli.')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=env())
    loaded = eval(r.stdout.strip().splitlines()[-1])
    assert loaded == ["livedance.cli.signals"], loaded
    for name, help_line in COMMANDS.items():
        assert name in r.stdout and help_line.split()[0] in r.stdout


def test_each_command_registers_the_help_line_of_the_table():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    helps = {a.dest: a.help for a in sub._choices_actions}
    assert helps == COMMANDS


# ============================================================================================
# the sweep: every command x every input class
# ============================================================================================
AUDIO = {  # command: (argv with {IN} and {D}, the output options it has)
    "features": (["features", "{IN}", "-o", "{D}/f.npy"], ["-o"]),
    "beats": (["beats", "{IN}", "-o", "{D}/b.beats"], ["-o"]),
    "classify": (["classify", "{IN}"], []),
    "choreograph": (["choreograph", "{IN}", "-o", "{D}/c.json", "--style", "C"], ["-o"]),
    "render": (["render", "{IN}", "-o", "{D}/r.mp4", "--size", "64x64", "--duration", "1",
                "--style", "C"], ["-o"]),
    "play": (["play", "{IN}", "--no-audio", "--duration", "1", "--style", "C", "--bvh",
              "{D}/p.bvh"], ["--bvh"]),
    "live": (["live", "{IN}", "--no-audio", "--duration", "2", "--style", "C", "--quiet",
              "--bvh", "{D}/l.bvh"], ["--bvh"]),
}
BAD_OPTION = {"features": ["--sr", "100"], "beats": ["--block", "0"],
              "classify": ["--windows", "0"], "choreograph": ["--scenario", "nope"],
              "render": ["--fps", "5"], "play": ["--fps", "500"], "live": ["--block", "0"]}
SECOND_OUTPUT = {"features": "--plot", "beats": "--plot", "render": "--bvh"}
MODEL_COMMANDS = ["classify", "choreograph", "render", "play", "live"]
CORPUS = {
    "corpus info": ["corpus", "info", "{IN}"],
    "corpus export-bvh": ["corpus", "export-bvh", "{IN}", "X-a", "-o", "{D}/e.bvh"],
    "train": ["train", "{IN}", "-o", "{D}/m.ldm", "--no-motion", "--jobs", "1"],
    "evaluate": ["evaluate", "{IN}", "--folds", "2", "--jobs", "1"],
    "discover": ["discover", "{IN}", "--branches", "2", "--shifts", "5"],
}
CORPUS_OUTPUT = {"corpus export-bvh": "-o", "train": "-o", "evaluate": "--json",
                 "discover": "--json"}
CORPUS_BAD_OPTION = {"corpus export-bvh": ["--units", "km"], "train": ["--jobs", "0"],
                     "evaluate": ["--folds", "1"], "discover": ["--fps", "1"],
                     "corpus info": ["--bogus"]}


def _audio_cases():
    cases = []
    exts = list(FORMATS)
    for i, (cmd, (_argv, outs)) in enumerate(AUDIO.items()):
        bad = [("missing", "nope.wav", ["nope.wav", "no such file"]),
               ("directory", "adir", ["adir", "directory"]),
               ("empty", "empty.wav", ["empty.wav", "empty"]),
               ("not-audio", "text.mp3", ["text.mp3", "not a readable"]),
               ("unsupported", "song.xyz", ["song.xyz", "unsupported"]),
               ("fifo", "pipe.wav", ["pipe.wav", "named pipe"]),
               ("device", "/dev/zero", ["/dev/zero", "character device"]),
               ("newline-name", "new\nline.wav", ["new\\nline.wav"])]
        for klass, name, needles in bad:
            cases.append((cmd, klass, dict(input=name, needles=needles)))
        ext = exts[i % len(exts)]
        for e in (exts if cmd in ("features", "beats") else [ext]):
            cases.append((cmd, f"cut-{e}", dict(input=f"cut.{e}", rc=0, warn=["cut short",
                                                                               f"cut.{e}"])))
        cases.append((cmd, "cut-strict", dict(input=f"cut.{ext}", extra=["--strict"],
                                              needles=["cut short", "--strict"])))
        cases.append((cmd, "bad-option-first", dict(input="nope.wav", extra=BAD_OPTION[cmd],
                                                    needles=[BAD_OPTION[cmd][0]])))
        if outs:
            cases.append((cmd, "output-is-input", dict(input="song.wav", out_is_input=outs[0],
                                                       needles=["is the input"])))
            cases.append((cmd, "output-exists", dict(input="song.wav", exists=True,
                                                     needles=["already exists"])))
            cases.append((cmd, "output-dir-missing", dict(input="song.wav", nodir=outs[0],
                                                          needles=["does not exist"])))
        if cmd in SECOND_OUTPUT:
            cases.append((cmd, "outputs-clash", dict(input="song.wav",
                                                     clash=SECOND_OUTPUT[cmd],
                                                     needles=["are the same file"])))
        if cmd in MODEL_COMMANDS:
            cases.append((cmd, "model-field", dict(input="song.wav", model="meters.ldm",
                                                   needles=["meters.ldm", "field meters.C"])))
            cases.append((cmd, "model-tampered", dict(input="song.wav", model="tampered.ldm",
                                                      needles=["tampered.ldm", "checksum"])))
    return cases


def _corpus_cases():
    cases = []
    for cmd in CORPUS:
        for klass, name, needles in [("missing", "nocorpus", ["nocorpus"]),
                                     ("a-file", "notes.txt", ["notes.txt"]),
                                     ("empty-dir", "emptydir", ["emptydir"]),
                                     ("fifo", "pipe", ["pipe"]),
                                     ("newline-name", "cor\npus", ["cor\\npus"])]:
            cases.append((cmd, klass, dict(input=name, needles=needles)))
        cases.append((cmd, "bad-option-first", dict(input="nocorpus",
                                                    extra=CORPUS_BAD_OPTION[cmd],
                                                    needles=[CORPUS_BAD_OPTION[cmd][0]])))
        if cmd in CORPUS_OUTPUT:
            cases.append((cmd, "output-is-input", dict(input="corpus/corpus.json",
                                                       out_is_input=CORPUS_OUTPUT[cmd],
                                                       needles=["is the input"])))
            cases.append((cmd, "output-exists", dict(input="corpus", exists=CORPUS_OUTPUT[cmd],
                                                     needles=["already exists"])))
        if cmd in ("train", "evaluate", "discover"):
            cases.append((cmd, "cut-strict", dict(input="corpus", cut_song=True,
                                                  extra=["--strict"],
                                                  needles=["s0.wav", "cut short", "--strict"])))
        if cmd.startswith("corpus"):
            for damage in DAMAGE:
                cases.append((cmd, f"cache-{damage}", dict(input="corpus", damage=damage,
                                                           rc=0, warn=["damaged cache entry"])))
    return cases


CAPTURE_TAKE = ["{CAP}/cam1.mp4", "{CAP}/cam2.mp4", "--calib", "{CAP}/cams.yaml", "--labels",
                "{CAP}/labels.json"]
CAPTURE = {  # the first video is the case's input
    "capture track": ["capture", "track", "{IN}", *CAPTURE_TAKE, "-o", "{D}/t.c3d"],
    "capture review": ["capture", "review", "{IN}", *CAPTURE_TAKE, "-o", "{D}/r.mp4"],
    "capture calibrate": ["capture", "calibrate", "{IN}", "{CAP}/cam1.mp4", "--cols", "8",
                          "--rows", "5", "-o", "{D}/cams.yaml"],
}
CAPTURE_BAD_OPTION = {"capture track": ["--threshold", "0"],
                      "capture review": ["--max-gap", "-1"],
                      "capture calibrate": ["--every", "0"]}
#: outputs that can be named like an input video (the take and a calibration cannot: their
#: suffix is refused first)
CAPTURE_VIDEO_OUTPUT = {"capture track": "--review", "capture review": "-o"}
CAPTURE_CLASH = {"capture track": ["--label", "--labels", "{D}/t.c3d"],
                 "capture review": ["--correct", "1", "--labels-out", "{D}/r.mp4"]}


def _capture_cases():
    cases = []
    for cmd in CAPTURE:
        for klass, name, needles in [
                ("missing", "nope.mp4", ["nope.mp4", "no such file"]),
                ("directory", "adir", ["adir", "directory"]),
                ("empty", "empty.wav", ["empty.wav", "empty"]),
                ("not-video", "text.mp3", ["text.mp3", "not a readable video"]),
                ("unsupported", "song.xyz", ["song.xyz", "not a readable video"]),
                ("fifo", "pipe.wav", ["pipe.wav", "named pipe"]),
                ("device", "/dev/zero", ["/dev/zero", "character device"]),
                ("newline-name", "new\nline.wav", ["new\\nline.wav"])]:
            cases.append((cmd, klass, dict(input=name, needles=needles)))
        cases.append((cmd, "bad-option-first", dict(input="nope.mp4",
                                                    extra=CAPTURE_BAD_OPTION[cmd],
                                                    needles=[CAPTURE_BAD_OPTION[cmd][0]])))
        cases.append((cmd, "output-exists", dict(input="capture/cam0.mp4", exists="-o",
                                                 needles=["already exists"])))
        cases.append((cmd, "output-dir-missing", dict(input="capture/cam0.mp4", nodir="-o",
                                                      needles=["does not exist"])))
        if cmd in CAPTURE_VIDEO_OUTPUT:
            cases.append((cmd, "output-is-input", dict(input="capture/cam0.mp4",
                                                       out_is_input=CAPTURE_VIDEO_OUTPUT[cmd],
                                                       needles=["is the input"])))
            cases.append((cmd, "outputs-clash", dict(input="capture/cam0.mp4",
                                                     extra=CAPTURE_CLASH[cmd],
                                                     needles=["are the same file"])))
            cases.append((cmd, "calibration-not-one", dict(
                input="capture/cam0.mp4", extra=["--calib", "{D}/notes.txt"],
                needles=["notes.txt", "calibration files are"])))
            cases.append((cmd, "labels-not-json", dict(
                input="capture/cam0.mp4", extra=["--labels", "{D}/notes.txt"],
                needles=["notes.txt", "not valid JSON"])))
    return cases


OTHER_CASES = [
    ("demo", "output-exists", dict(argv=["demo", "-o", "{D}/d.mp4"], exists="d.mp4",
                                   needles=["already exists"])),
    ("demo", "output-is-input", dict(argv=["demo", "-o", "{D}/meters.ldm", "--force",
                                           "--model", "{D}/meters.ldm"],
                                     needles=["is the input"])),
    ("demo", "model-field", dict(argv=["demo", "-o", "{D}/d.mp4", "--model", "{D}/meters.ldm"],
                                 needles=["field meters.C"])),
    ("demo", "bad-option-first", dict(argv=["demo", "--bpm", "10", "--model", "{D}/none.ldm"],
                                      needles=["--bpm"])),
    ("devices", "bad-option", dict(argv=["devices", "--bogus"], needles=["--bogus"])),
]


def _sweep():
    return [*_audio_cases(), *_corpus_cases(), *_capture_cases(), *OTHER_CASES]


SWEEP = _sweep()


def _prepare(kit, d: Path, cmd: str, spec: dict) -> list[str]:
    """Make the case's inputs in ``d`` and return its argv."""
    copy_into(kit, d, "song", "bad_model", "tampered_model")
    for ext in FORMATS:
        copy_into(kit, d, f"cut.{ext}")
    copy_into(kit, d, "text", "empty", "unsupported")
    shutil.copytree(kit.corpus, d / "corpus")
    shutil.copytree(kit.capture, d / "capture")
    (d / "adir").mkdir()
    (d / "emptydir").mkdir()
    (d / "notes.txt").write_text("not a corpus\n")
    os.mkfifo(d / "pipe.wav")
    os.mkfifo(d / "pipe")
    (d / "new\nline.wav").write_bytes(b"\0" * 16)
    (d / "cor\npus").mkdir()
    if "argv" in spec:
        argv = [a.replace("{D}", str(d)) for a in spec["argv"]]
        if spec.get("exists"):
            (d / spec["exists"]).write_text("precious")
        return argv
    if cmd in AUDIO:
        argv = list(AUDIO[cmd][0])
    elif cmd in CAPTURE:
        argv = list(CAPTURE[cmd])
    else:
        argv = list(CORPUS[cmd])
    src = spec["input"]
    inp = src if src.startswith("/") else str(d / src)
    argv += spec.get("extra", [])
    argv = [a.replace("{IN}", inp).replace("{D}", str(d)).replace("{CAP}", str(d / "capture"))
            for a in argv]
    if spec.get("model"):
        argv += ["--model", str(d / spec["model"])]
    if spec.get("out_is_input"):
        opt = spec["out_is_input"]
        if opt in argv:
            argv[argv.index(opt) + 1] = inp
        else:
            argv += [opt, inp]
        argv.append("--force")
    if spec.get("exists"):
        opt = spec["exists"] if isinstance(spec["exists"], str) else \
            (AUDIO[cmd][1][0] if cmd in AUDIO else CORPUS_OUTPUT[cmd])
        if opt not in argv:
            argv += [opt, str(d / "out.json")]
        Path(argv[argv.index(opt) + 1]).write_text("precious")
    if spec.get("nodir"):
        opt = spec["nodir"]
        argv[argv.index(opt) + 1] = str(d / "no-such-dir" / "out")
    if spec.get("clash"):
        other = argv[argv.index(AUDIO[cmd][1][0]) + 1] if cmd != "render" else str(d / "x.out")
        if cmd == "render":
            argv += ["--bvh", other, "--json", other]
        else:
            argv += [spec["clash"], other]
    if spec.get("cut_song"):
        s0 = d / "corpus" / "music" / "s0.wav"
        cut(s0, s0, 0.6)
    if spec.get("damage"):
        c = d / "case-cache"
        load_corpus(d / "corpus", progress=False, cache_path=c)
        (entry,) = c.glob("solved-*.npz")
        entry.write_bytes(DAMAGE[spec["damage"]](entry.read_bytes()))
    return argv


@pytest.mark.parametrize("cmd,klass,spec", SWEEP, ids=[f"{c}-{k}" for c, k, _ in SWEEP])
def test_sweep(kit, tmp_path, capsys, monkeypatch, cmd, klass, spec):
    d = tmp_path / "case"
    d.mkdir()
    if spec.get("damage"):
        monkeypatch.setenv("LIVEDANCE_CACHE", str(d / "case-cache"))
    argv = _prepare(kit, d, cmd, spec)
    if spec.get("damage"):
        pass  # the damaged entry is part of the case's inputs
    before = snapshot(d)
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        rc = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err + out
    msgs = messages(err)
    if spec.get("rc", 2) == 0:
        assert rc == 0, err
        warns = [m for m in msgs if m.startswith("livedance: warning:")]
        assert len(warns) == 1 and len(msgs) == 1, err
        assert all(n in warns[0] for n in spec["warn"]), (spec["warn"], warns[0])
    else:
        _one_error(rc, err, *spec.get("needles", []))
    after = snapshot(d)
    changed = [k for k, v in before.items() if after.get(k) != v and "case-cache" not in k]
    assert changed == [], changed  # nothing overwritten (nor removed)
    new = sorted(set(after) - set(before))
    if rc != 0:
        assert new == [], new  # a refused run writes nothing
    else:
        assert all(not n.startswith(".") and "/." not in n for n in new), new
        assert all(".tmp-" not in n and ".rec-" not in n for n in new), new
    assert leftovers(d) == []


# --------------------------------------------------------------------------------------------
# the sweep's signal column: SIGTERM in the middle of every command's work
# --------------------------------------------------------------------------------------------
SIGNAL_RUNS = {
    "demo": ["demo", "-o", "{D}/demo.mp4", "--seconds", "60", "--size", "320x180"],
    "features": ["features", "{LONG}", "-o", "{D}/f.npy", "--kind", "cscc"],
    "beats": ["beats", "{LONG}", "-o", "{D}/b.beats"],
    "corpus info": ["corpus", "info", "{BIG}", "--no-cache"],
    "corpus export-bvh": ["corpus", "export-bvh", "{BIG}", "X-c", "-o", "{D}/e.bvh",
                          "--no-cache"],
    "classify": ["classify", "{LONG}"],
    "choreograph": ["choreograph", "{LONG}", "-o", "{D}/c.json"],
    "render": ["render", "{SONG}", "-o", "{D}/r.mp4", "--size", "320x180", "--style", "C"],
    "play": ["play", "{SONG}", "--no-audio", "--style", "C", "--bvh", "{D}/p.bvh"],
    "live": ["live", "{SONG}", "--no-audio", "--quiet", "--bvh", "{D}/l.bvh"],
    "train": ["train", "{CORPUS}", "-o", "{D}/m.ldm", "--jobs", "2"],
    "evaluate": ["evaluate", "{CORPUS}", "--folds", "2", "--json", "{D}/e.json"],
    "discover": ["discover", "{CORPUS}", "--json", "{D}/d.json"],
    "abtest make": ["abtest", "make", "{LONG}", "--out", "{D}/kit", "--seconds", "4",
                    "--size", "160x90", "--style", "C", "--jobs", "1"],
    "capture track": ["capture", "track", "{TAKE}/cam0.mp4", "{TAKE}/cam1.mp4",
                      "{TAKE}/cam2.mp4", "--calib", "{TAKE}/cams.yaml", "--labels",
                      "{TAKE}/labels.json", "-o", "{D}/t.c3d", "--csv", "--review", "{D}/t.mp4"],
    "capture review": ["capture", "review", "{TAKE}/cam0.mp4", "{TAKE}/cam1.mp4",
                       "{TAKE}/cam2.mp4", "--calib", "{TAKE}/cams.yaml", "--labels",
                       "{TAKE}/labels.json", "-o", "{D}/r.mp4"],
    "capture calibrate": ["capture", "calibrate", "{BOARD}/board0.mp4", "{BOARD}/board1.mp4",
                          "{BOARD}/board2.mp4", "--cols", "8", "--rows", "5", "--square", "55",
                          "--every", "1", "-o", "{D}/cams.yaml"],
}
#: ``devices`` lists the sound cards and ``events`` summarises a log: both end at once, with
#: no work to interrupt (``abtest serve`` and ``report`` are covered in tests/test_abtest_*).
NO_SIGNAL = {"devices", "events"}
#: the commands with sub-steps, swept by their steps
STEPPED = {"corpus": {"corpus info", "corpus export-bvh"}, "abtest": {"abtest make"},
           "capture": {"capture track", "capture review", "capture calibrate"}}


def test_sweep_sigterm_stops_every_command_cleanly(kit, tmp_path_factory):
    """All commands at once, each sent SIGTERM 0.5 s into its work: exit 143, one line, no
    partial output (a take, if any, complete), nothing left behind."""
    assert set(SIGNAL_RUNS) | NO_SIGNAL == ({*COMMANDS} - set(STEPPED)).union(*STEPPED.values())
    base = tmp_path_factory.mktemp("signals")
    long = base / "long.wav"
    sf.write(long, make_tune(bpm=124, bars=100, sr=22050, seed=5).y, 22050)
    big = make_corpus(base / "big", n_songs=2, bars=4)
    from _synth import synth_angles, synth_markers, synth_skeleton

    from livedance.data.c3d import write_c3d

    ssk = synth_skeleton()
    labels, xyz = synth_markers(ssk, synth_angles(ssk, n=6000))
    write_c3d(big / "mocap" / "session.c3d", labels, xyz, 80.0)
    take = make_capture_take(base / "take", n_frames=240)    # 8 s of three views
    make_board_videos(base / "board")
    runs = {}
    for name, argv in SIGNAL_RUNS.items():
        d = base / name.replace(" ", "-")
        d.mkdir()
        args = [a.replace("{D}", str(d)).replace("{LONG}", str(long)).replace(
            "{BIG}", str(big)).replace("{SONG}", str(kit.song)).replace(
            "{CORPUS}", str(kit.corpus)).replace("{TAKE}", str(take)).replace(
            "{BOARD}", str(base / "board")) for a in argv]
        p = _popen(args, LIVEDANCE_CACHE=d / "cache")
        runs[name] = (p, d, time.time())
    try:
        pending = dict(runs)
        deadline = time.time() + 400
        while pending and time.time() < deadline:
            for name, (p, d, _t0) in list(pending.items()):
                if p.poll() is not None:
                    del pending[name]
                elif _handlers_ready(p.pid, signal.SIGTERM) and (
                        any(d.glob(".*.rec-*")) or name not in ("play", "live")):
                    if not hasattr(p, "ready_at"):
                        p.ready_at = time.time()
                    elif time.time() - p.ready_at > 0.5:
                        p.send_signal(signal.SIGTERM)
                        del pending[name]
            time.sleep(0.05)
        results = {name: (*p.communicate(timeout=120), p.returncode)
                   for name, (p, d, t0) in runs.items()}
    finally:
        for p, _, _ in runs.values():
            if p.poll() is None:
                p.kill()
    bad = {}
    for name, (_out, err, rc) in results.items():
        d = runs[name][1]
        files = sorted(q.name for q in d.iterdir() if q.name != "cache")
        takes = [d / f for f in files if f.endswith(".bvh")]
        ok = (rc == 143 and messages(err) == ["livedance: interrupted (SIGTERM)"]
              and "Traceback" not in err and leftovers(d) == []
              and all(_bvh_rows(t)[0] == _bvh_rows(t)[1] for t in takes)
              and all(f.endswith(".bvh") for f in files))
        if not ok:
            bad[name] = (rc, messages(err)[-3:], files)
    assert not bad, bad


@pytest.mark.parametrize("turned_into", [ImportError, SystemError, RuntimeError, OSError])
def test_a_stop_inside_a_c_extension_is_still_the_clean_stop(monkeypatch, capsys, turned_into):
    """SIGTERM landing while numpy imports (the sweep met it on a busy machine) comes out of
    the C code as another error with the stop as its context: exit 143 and the one line."""
    import livedance.cli.devices as devices

    def run(args):
        try:
            signal.raise_signal(signal.SIGTERM)
        except KeyboardInterrupt as exc:
            raise turned_into("numpy failed to import") from exc
        return 0

    monkeypatch.setattr(devices, "run", run)
    assert main(["devices"]) == 143
    assert messages(capsys.readouterr().err) == ["livedance: interrupted (SIGTERM)"]
