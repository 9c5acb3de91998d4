"""Streaming sinks: OSC over real UDP, the streaming BVH recorder, the player's clock."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from _udp import Receiver, decode

from livedance.errors import LivedanceError
from livedance.frames import Frame, FrameBuilder, Kinematics, MotionSource, StopPlayback, fast_fk
from livedance.motion.skeleton import canonical_skeleton
from livedance.motion.synthesize import Motion
from livedance.sinks.base import Sink, parse_host_port
from livedance.sinks.player import Player

FPS = 60.0


def _motion(n=150, t0=0.25, seed=0, sk=None):
    """Smooth random poses on a 120 BPM beat grid, figures changing at frames 50 and 90."""
    sk = sk or canonical_skeleton()
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    a = sk.zero_pose(n)
    phase = rng.uniform(0, 2 * np.pi, sk.n_dof)
    amp = rng.uniform(0.05, 0.6, sk.n_dof)
    amp[:3] = 0.1
    a += amp * np.sin(2 * np.pi * 0.7 * t[:, None] + phase)
    times = t0 + t
    beats = np.arange(0.0, 4.0, 0.5)
    beat = times / 0.5
    labels = np.array((["C-1"] * 50 + ["C-2"] * 40 + ["C-HOLD"] * n)[:n])
    m = Motion(a, FPS, t0, labels, beat, t0 + np.array([50, 90]) / FPS)
    bib = (np.arange(len(beats)) % 4) + 1
    return MotionSource(m, sk, beats, bib, "C", 4), m, sk


class Collect(Sink):
    """Records what it is sent (frame index, send time)."""

    def __init__(self, every_frame=False, delay=0.0, stop_at=None):
        self.every_frame, self.delay, self.stop_at = every_frame, delay, stop_at
        self.got: list[tuple[int, float]] = []
        self.opened = self.closed = self.aborted = 0

    def open(self):
        self.opened += 1
        return self

    def send(self, frame):
        if self.stop_at is not None and frame.index >= self.stop_at:
            raise StopPlayback
        self.got.append((frame.index, time.perf_counter()))
        if self.delay:
            time.sleep(self.delay)

    def close(self):
        self.closed += 1

    def abort(self):
        self.aborted += 1


# --------------------------------------------------------------------------------------------
# frames
# --------------------------------------------------------------------------------------------
def test_motion_source_frames_match_whole_motion_fk():
    src, m, sk = _motion()
    pos, world = sk.fk(m.angles, return_rotations=True)
    for i in (0, 63, 64, 65, 149):
        f = src.frame(i)
        np.testing.assert_allclose(f.positions, pos[i], atol=1e-12)
        np.testing.assert_allclose(f.rotations, world[i], atol=1e-12)
        assert f.time_s == pytest.approx(m.t0 + i / FPS)
    f = src.frame(30)  # t = 0.75 s: beat 1.5 (beat_in_bar 2), halfway through it
    assert f.beat_in_bar == 2 and f.beat_time == pytest.approx(0.5)
    assert f.bar_phase == pytest.approx(1.5 / 4) and f.bpm == pytest.approx(120.0)
    late = src.frame(149)  # after the last beat (3.5 s): extrapolated on the beat grid
    k = int(np.floor(late.beat))
    assert late.beat_time == pytest.approx(0.5 * k) and late.beat_in_bar == k % 4 + 1
    with pytest.raises(IndexError):
        src.frame(150)


# --------------------------------------------------------------------------------------------
# OSC
# --------------------------------------------------------------------------------------------
def test_bundle_template_bytes_equal_python_osc():
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message_builder import OscMessageBuilder

    from livedance.sinks.osc import BundleTemplate

    tpl = BundleTemplate([("/a/frame", "ifff"), ("/VMC/Ext/Bone/Pos", "sfff", ["LeftHand"])])
    got = tpl.pack(np.array([0.5, -1.25, 3.0, 1.0, 2.0, -3.5]), np.array([42]))
    bb = OscBundleBuilder(IMMEDIATELY)
    m1 = OscMessageBuilder("/a/frame")
    m1.add_arg(42, "i")
    for v in (0.5, -1.25, 3.0):
        m1.add_arg(v, "f")
    m2 = OscMessageBuilder("/VMC/Ext/Bone/Pos")
    m2.add_arg("LeftHand", "s")
    for v in (1.0, 2.0, -3.5):
        m2.add_arg(v, "f")
    bb.add_content(m1.build())
    bb.add_content(m2.build())
    assert got == bb.build().dgram


def test_osc_over_udp_decodes_to_the_pose_and_fires_events_at_changes():
    from livedance.motion.rotations import quat_to_matrix
    from livedance.sinks.osc import OscSink

    src, m, sk = _motion()
    with Receiver() as rx:
        with OscSink("127.0.0.1", rx.port, skeleton=sk) as osc:
            for f in src:
                osc.send(f)
                if f.index % 20 == 0:
                    time.sleep(0.002)  # let the receiver keep up (loopback buffer)
        got = rx.stop()
    msgs = [decode(d) for _, d in got]
    assert len(msgs) == len(m.angles) + 1  # one bundle per frame, then /stop
    last_t = float(np.float32(src.frame(149).time_s))
    assert msgs[-1] == [("/livedance/stop", [pytest.approx(last_t)])]
    pos = sk.fk(m.angles)
    beats_at, figures_at = [], []
    for i, bundle in enumerate(msgs[:-1]):
        d = dict(bundle)
        idx, t, beat, phase = d["/livedance/frame"]
        assert idx == i and t == pytest.approx(m.t0 + i / FPS, abs=1e-5)
        np.testing.assert_allclose(d["/livedance/pose"], m.angles[i], rtol=1e-6, atol=1e-6)
        for j, nm in enumerate(sk.names):
            v = np.array(d[f"/livedance/joint/{nm}"])
            np.testing.assert_allclose(v[:3], pos[i, j], atol=1e-6)
            assert np.linalg.norm(v[3:]) == pytest.approx(1.0, abs=1e-6)
            np.testing.assert_allclose(quat_to_matrix(v[3:]), src.frame(i).rotations[j],
                                       atol=1e-5)
        if "/livedance/beat" in d:
            k, bib, meter, bpm, bt = d["/livedance/beat"]
            beats_at.append(i)
            assert (bib, meter) == (k % 4 + 1, 4) and bpm == pytest.approx(120.0)
            assert bt == pytest.approx(0.5 * k) and 0 <= m.times[i] - bt < 1 / FPS + 1e-9
        if "/livedance/figure" in d:
            figures_at.append((i, d["/livedance/figure"]))
    # beats every 0.5 s = 30 frames; the stream starts at beat 0.5 (t0 = 0.25 s): no beat there
    k = np.floor(m.beat + 1e-6)
    expect = [i for i in range(1, len(k)) if k[i] > k[i - 1]]
    assert beats_at == expect and len(expect) == 5
    assert figures_at == [(0, ["C-1", "C"]), (50, ["C-2", "C"]), (90, ["HOLD", "C"])]


@pytest.mark.parametrize("text, needle", [
    ("localhost", "expected HOST:PORT"), ("127.0.0.1:", "expected HOST:PORT"),
    ("127.0.0.1:abc", "not a number"), ("127.0.0.1:0", "1..65535"),
    ("127.0.0.1:70000", "1..65535"), (":9000", "expected HOST:PORT")])
def test_bad_host_port_is_a_one_line_error(text, needle):
    with pytest.raises(LivedanceError, match=needle) as ei:
        parse_host_port(text)
    assert "\n" not in str(ei.value)


def test_osc_sink_rejects_unresolvable_hosts_and_bad_prefixes():
    from livedance.sinks.osc import OscSink

    with pytest.raises(LivedanceError, match="cannot resolve host"):
        OscSink("no-such-host.invalid", 9000)
    with pytest.raises(LivedanceError, match="port must be"):
        OscSink("127.0.0.1", 0)
    with pytest.raises(LivedanceError, match="prefix"):
        OscSink("127.0.0.1", 9000, prefix="livedance")
    assert parse_host_port("[::1]:9000") == ("::1", 9000)


# --------------------------------------------------------------------------------------------
# BVH recorder
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("units", ["m", "cm"])
def test_streamed_bvh_equals_write_bvh(tmp_path, units):
    from livedance.motion.bvh import read_bvh, write_bvh
    from livedance.sinks.bvhstream import BvhRecorder

    src, m, sk = _motion(n=70)
    with BvhRecorder(tmp_path / "s.bvh", sk, FPS, units=units) as rec:
        for f in src:
            rec.send(f)
    write_bvh(tmp_path / "w.bvh", sk, m.angles, FPS, units=units)
    assert (tmp_path / "s.bvh").read_bytes() == (tmp_path / "w.bvh").read_bytes()
    back = read_bvh(tmp_path / "s.bvh", units=units)
    np.testing.assert_allclose(back.angles, m.angles, atol=2e-5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.bvh", "w.bvh"]


def test_bvh_recorder_leaves_no_partial_file_when_interrupted(tmp_path):
    from livedance.sinks.bvhstream import BvhRecorder

    src, m, sk = _motion(n=40)
    out = tmp_path / "take.bvh"
    with pytest.raises(RuntimeError):
        with BvhRecorder(out, sk, FPS) as rec:
            for f in src:
                rec.send(f)
                if f.index == 20:
                    assert any(p.name.startswith(".take.bvh.rec") for p in tmp_path.iterdir())
                    raise RuntimeError("crash mid-take")
    assert list(tmp_path.iterdir()) == []
    # an existing file is never touched by a failed take, even with force
    out.write_text("precious")
    with pytest.raises(RuntimeError):
        with BvhRecorder(out, sk, FPS, force=True) as rec:
            rec.send(src.frame(0))
            raise RuntimeError("crash")
    assert out.read_text() == "precious" and len(list(tmp_path.iterdir())) == 1
    with pytest.raises(LivedanceError, match="already exists"):
        BvhRecorder(out, sk, FPS)


def test_player_keeps_every_frame_for_recorders_and_the_take_on_ctrl_c(tmp_path):
    from livedance.motion.bvh import read_bvh
    from livedance.sinks.bvhstream import BvhRecorder

    src, m, sk = _motion(n=60)

    class CtrlC(Collect):
        def send(self, frame):
            if frame.index >= 30:
                raise KeyboardInterrupt
            super().send(frame)

    rec = BvhRecorder(tmp_path / "t.bvh", sk, FPS)
    st = Player(src, [CtrlC(), rec]).run()
    assert st.stopped == "interrupted"
    back = read_bvh(tmp_path / "t.bvh")
    assert len(back.angles) == rec.frames >= 30  # the frames played were recorded
    np.testing.assert_allclose(back.angles, m.angles[:len(back.angles)], atol=2e-5)


# --------------------------------------------------------------------------------------------
# player
# --------------------------------------------------------------------------------------------
def test_player_sends_frames_on_the_clock():
    src, m, sk = _motion(n=60, t0=0.0)
    sink = Collect()
    t_start = time.perf_counter()
    st = Player(src, [sink]).run()
    idx = np.array([i for i, _ in sink.got])
    at = np.array([t for _, t in sink.got]) - t_start
    assert st.stopped == "end" and sink.opened == sink.closed == 1 and not sink.aborted
    assert st.sent + st.dropped == 60 - st.first and st.sent >= 55
    # each frame leaves when it is due (t0 + i/fps), never before, rarely much later
    late = at - idx / FPS
    assert late.min() > -2e-3 and np.median(late) < 5e-3


def test_late_player_drops_frames_instead_of_drifting():
    src, m, sk = _motion(n=60, t0=0.0)
    slow, rec = Collect(delay=0.04), Collect(every_frame=True)
    t_start = time.perf_counter()
    st = Player(src, [slow, rec]).run()
    took = time.perf_counter() - t_start
    idx = [i for i, _ in slow.got]
    assert st.dropped > 20 and st.sent + st.dropped == 60
    assert all(b > a for a, b in zip(idx, idx[1:])) and max(np.diff(idx)) >= 2
    assert took < 1.0 + 0.2  # kept the music's pace: 1 s of frames in about 1 s
    assert [i for i, _ in rec.got] == list(range(60))  # the recorder caught up every frame


def test_a_sink_can_stop_playback_and_errors_abort_all_sinks():
    src, m, sk = _motion(n=60, t0=0.0)
    a, b = Collect(), Collect(stop_at=10)
    st = Player(src, [a, b]).run()
    assert st.stopped == "sink" and a.closed == b.closed == 1 and not a.aborted

    class Boom(Collect):
        def send(self, frame):
            raise ValueError("sink failed")

    c = Collect()
    with pytest.raises(ValueError):
        Player(src, [c, Boom()]).run()
    assert c.aborted == 1 and not c.closed


def _pulse_output():
    """sounddevice with PortAudio's 'pulse' device on a running PulseAudio, or skip."""
    import shutil
    import subprocess

    if not shutil.which("pactl") or subprocess.run(["pactl", "info"],
                                                   capture_output=True).returncode != 0:
        pytest.skip("no PulseAudio server running (.ci/run starts one)")
    try:
        import sounddevice as sd
    except (ImportError, OSError):
        pytest.skip("PortAudio not installed")
    if not any(d["name"] == "pulse" and d["max_output_channels"] > 0
               for d in sd.query_devices()):
        pytest.skip("PortAudio has no 'pulse' output (install libasound2-plugins)")


def test_audio_clock_follows_a_real_playback_and_the_player_stays_on_it():
    from livedance.sinks.player import AudioClock

    _pulse_output()
    sr = 44100
    y = (0.1 * np.sin(2 * np.pi * 440 * np.arange(int(1.5 * sr)) / sr)).astype(np.float32)
    clock = AudioClock(y, sr, start_s=10.0, device="pulse")
    samples = []
    w0 = time.perf_counter()
    clock.start()
    try:
        while not clock.finished and time.perf_counter() - w0 < 20.0:
            samples.append((time.perf_counter(), clock.time(), clock._pos))
            time.sleep(0.005)
    finally:
        clock.stop()
    w, t, written = np.array(samples).T
    assert clock.finished and t[-1] == pytest.approx(11.5, abs=0.01)
    # never backwards, never past the audio written, never faster than real time (a device
    # may stall — PulseAudio's ALSA plugin does at start-up and under load — the clock then
    # waits with the sound), and never behind the audio written by more than a buffer
    assert np.all(np.diff(t) >= 0) and np.all(t <= 10.0 + written / sr + 1e-9)
    assert np.all(np.diff(t) <= np.diff(w) + 0.05)
    flowing = written > 0.1 * sr
    assert np.all((10.0 + written / sr - t)[flowing] < 0.25)
    # the player on that clock: every frame of a 1 s dance, none early
    src, m, sk = _motion(n=60, t0=0.0)
    sink = Collect()
    clock = AudioClock(np.zeros(int(1.2 * sr), np.float32), sr, device="pulse")
    st = Player(src, [sink], clock).run()
    assert st.stopped == "end" and st.sent + st.dropped == 60 and st.sent >= 50


def test_fast_quaternions_equal_scipy_including_half_turns():
    from scipy.spatial.transform import Rotation

    from livedance.motion.rotations import matrix_to_quat, quat_to_matrix
    from livedance.sinks.base import quat_from_matrix

    R = Rotation.random(500, random_state=1).as_matrix()
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]], float)
    half = Rotation.from_rotvec(np.pi * axes / np.linalg.norm(axes, axis=1)[:, None]
                                ).as_matrix()  # w = 0: the case scipy and Shepperd agree least
    for m in (R, half, np.eye(3)[None]):
        q = quat_from_matrix(m)
        ref = matrix_to_quat(m)
        ref = ref * np.sign(np.sum(q * ref, axis=-1, keepdims=True))
        np.testing.assert_allclose(q, ref, atol=1e-9)
        np.testing.assert_allclose(quat_to_matrix(q), m, atol=1e-9)
        assert np.all(q[..., 0] >= 0)


def test_a_stream_starting_just_after_a_beat_announces_it():
    src, m, sk = _motion(n=10, t0=0.505)  # 5 ms after beat 1 (0.5 s)
    assert src.frame(0).beat_start == 1 and src.frame(1).beat_start is None
    src, m, sk = _motion(n=10, t0=0.52)  # 20 ms after: more than a frame, not announced
    assert src.frame(0).beat_start is None


def test_a_beat_starts_on_the_first_frame_that_reaches_it_and_figures_on_each_change():
    src, m, sk = _motion()  # 120 BPM from t0 = 0.25 s at 60 fps: a beat every 30 frames
    starts = [(f.index, f.beat_start) for f in src if f.beat_start is not None]
    assert starts == [(15, 1), (45, 2), (75, 3), (105, 4), (135, 5)]
    assert [f.index for f in src if f.figure_start] == [0, 50, 90]


def test_audio_clock_without_portaudio_gives_the_install_hint(monkeypatch):
    import sys

    from livedance.sinks.player import AudioClock

    monkeypatch.setitem(sys.modules, "sounddevice", None)  # import now raises ImportError
    with pytest.raises(LivedanceError, match="libportaudio2.*--no-audio") as ei:
        AudioClock(np.zeros(100, np.float32), 22050).start()
    assert "\n" not in str(ei.value)


def test_fast_fk_equals_skeleton_fk_and_frame_builder_equals_motion_source():
    sk = canonical_skeleton()
    a = np.random.default_rng(4).uniform(-3.0, 3.0, (40, sk.n_dof))
    pos, world, local = fast_fk(sk, a)
    P, W = sk.fk(a, return_rotations=True)
    np.testing.assert_allclose(pos, P, atol=1e-12)
    np.testing.assert_allclose(world, W, atol=1e-12)
    np.testing.assert_allclose(local, sk.split(a)[1], atol=1e-12)
    one = fast_fk(sk, a[7])
    np.testing.assert_allclose(one[0][0], P[7], atol=1e-12)
    # a live source building frames block by block gives the frames of the offline source,
    # events included
    src, m, sk = _motion()
    ref = list(src)
    for cut in ([150], [1] * 150, [7, 60, 1, 82]):
        fb = FrameBuilder(sk, FPS, meter=4)
        got, i = [], 0
        for n in cut:
            rows = ref[i:i + n]
            got += fb.build([f.time_s for f in rows], m.angles[i:i + n],
                            [f.label for f in rows], [f.beat for f in rows],
                            [f.beat_in_bar for f in rows], [f.bpm for f in rows],
                            [f.style for f in rows], [4] * n)
            i += n
        assert [f.index for f in got] == list(range(150))
        for f, r in zip(got, ref, strict=True):
            for name in ("positions", "rotations", "local", "angles"):
                np.testing.assert_allclose(getattr(f, name), getattr(r, name), atol=1e-12)
            assert (f.label, f.beat_in_bar, f.meter, f.style, f.figure_start) == \
                (r.label, r.beat_in_bar, r.meter, r.style, r.figure_start)
            assert f.beat_start == r.beat_start
            assert f.bar_phase == pytest.approx(r.bar_phase, abs=1e-9)
            assert f.beat_time == pytest.approx(r.beat_time, abs=1e-9)
    assert FrameBuilder(sk, FPS).build([], [], [], [], [], [], []) == []


def test_a_frames_kinematics_are_made_once_per_block_when_a_sink_first_reads_them():
    sk = canonical_skeleton()
    a = np.random.default_rng(5).uniform(-1.0, 1.0, (5, sk.n_dof))
    n = [0]

    class Counting(type(sk)):
        def fk_matrices(self, *args, **kw):
            n[0] += 1
            return super().fk_matrices(*args, **kw)

    csk = Counting(sk.names, sk.parents, sk.offsets, sk.orders)
    frames = FrameBuilder(csk, FPS).build(np.arange(5) / FPS, a, ["C-0"] * 5, np.zeros(5),
                                          np.ones(5), np.full(5, 120.0), ["C"] * 5)
    assert n[0] == 0 and not frames[0].kinematics.computed  # nobody asked yet
    P, W = sk.fk(a, return_rotations=True)
    np.testing.assert_allclose(frames[3].positions, P[3], atol=1e-12)
    np.testing.assert_allclose(frames[1].rotations, W[1], atol=1e-12)
    np.testing.assert_allclose(frames[4].local, sk.split(a)[1][4], atol=1e-12)
    assert n[0] == 1  # the whole block at once, read by every frame of it
    moved = replace(frames[2], wall_time=1.0)  # a copy made by the player keeps its pose
    np.testing.assert_allclose(moved.positions, P[2], atol=1e-12)
    assert n[0] == 1


def test_a_late_player_carries_the_skipped_frames_beat_and_figure_onto_the_next_frame():
    """A sink that holds the player up makes it skip frames; the frame it then sends says that
    a beat and a figure started meanwhile, so a beat-driven receiver misses none."""

    class Slow(Collect):
        def send(self, frame):
            super().send(frame)
            self.frames = getattr(self, "frames", []) + [frame]
            if frame.index == 40:
                time.sleep(0.25)  # 15 frames late: frames 41..55 are skipped

    src, m, sk = _motion()
    sink = Slow()
    st = Player(src, [sink]).run()
    assert st.dropped >= 10
    got = {f.index: f for f in sink.frames}
    after = min(i for i in got if i > 41)
    assert 45 not in got and 50 not in got  # beat 2 and figure C-2 started in the skipped
    assert got[after].beat_start == 2 and got[after].figure_start
    assert sum(f.beat_start is not None for f in sink.frames) == 5


def _status_frame(t, beat, bpm, style, label="", bib=1):
    z = np.zeros((1, 3))
    return Frame(0, t, np.zeros(3), Kinematics.given(z, np.zeros((1, 3, 3)),
                                                     np.zeros((1, 3, 3))), 0, label, beat,
                 bib, 0.0, 4, bpm, t, style, 10.0)


def test_status_line_reports_events_and_keeps_one_terminal_line():
    import io

    from livedance.sinks.status import StatusLine

    script = ([(0.1 * i, -1.0, 0.0, "") for i in range(20)]  # listening
              + [(2.0 + 0.1 * i, 0.2 * i, 120.0, "C") for i in range(40)]  # dancing
              + [(6.0 + 0.1 * i, -1.0, 0.0, "") for i in range(10)]  # a pause
              + [(7.0 + 0.1 * i, 20 + 0.2 * i, 100.0, "R") for i in range(10)])  # a rumba
    for tty in (False, True):
        buf = io.StringIO()
        with StatusLine(buf, tty=tty) as st:
            for t, b, bpm, style in script:
                st.send(_status_frame(t, b, bpm, style, "C-3" if style else ""))
        assert [e.split("s  ", 1)[1] for e in st.events] == [
            "style C (cha-cha)", "beat found", "no beat: standing", "style changes to R (rumba)",
            "the beat is back"]
        text = buf.getvalue()
        if tty:  # a line rewritten in place, events on their own lines, a newline at the end
            assert text.count("\r") > 10 and "BPM" in text and text.endswith("\n")
        else:
            assert text.splitlines() == st.events
