"""Video writer: frame count, duration, audio track length and sync, atomic writes, errors."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from livedance.errors import LivedanceError
from livedance.sinks.video import probe_video, write_video

av = pytest.importorskip("av")


def _frames(n, flash=None, h=64, w=96):
    for i in range(n):
        yield np.full((h, w, 3), 255 if i == flash else 20, np.uint8)


def _decode_audio(path):
    with av.open(str(path)) as c:
        a = c.streams.audio[0]
        frames = list(c.decode(a))
        t0 = float(frames[0].pts * a.time_base)
        return np.concatenate([f.to_ndarray() for f in frames], axis=1), a.rate, t0


def _flash_time(path):
    with av.open(str(path)) as c:
        for fr in c.decode(video=0):
            if fr.to_ndarray(format="gray").mean() > 128:
                return float(fr.pts * fr.time_base)
    return None


def test_frames_duration_and_audio_from_array_in_sync(tmp_path):
    fps, n, sr = 30, 45, 44100
    y = np.zeros(sr * 3, np.float32)
    y[int(1.0 * sr):int(1.0 * sr) + 300] = 0.8        # click at 1.0 s ...
    out = tmp_path / "a.mp4"
    info = write_video(out, _frames(n, flash=30), fps, audio=y, audio_rate=sr)  # ... flash too
    assert (info.n_frames, info.width, info.height) == (n, 96, 64)
    assert info.duration == pytest.approx(1.5) and info.audio_samples == int(1.5 * sr)
    back = probe_video(out)
    assert back.n_frames == n and back.fps == pytest.approx(fps) and back.audio_rate == sr
    # the decoded track lasts as long as the video, up to AAC's 1024-sample frame
    assert 0 <= back.audio_samples - int(1.5 * sr) < 1024 + 1
    x, rate, t0 = _decode_audio(out)
    t_click = t0 + np.argmax(np.abs(x[0]) > 0.3) / rate
    assert t_click == pytest.approx(1.0, abs=0.005)
    assert _flash_time(out) == pytest.approx(t_click, abs=1.0 / fps)


def test_audio_from_file_with_offset_stereo_and_padding(tmp_path):
    sr = 22050
    st = np.zeros((sr * 2, 2), np.float32)
    st[int(1.25 * sr):int(1.25 * sr) + 200, 1] = 0.7   # click in the right channel at 1.25 s
    wav = tmp_path / "song.wav"
    sf.write(wav, st, sr)
    out = tmp_path / "b.mp4"
    # start 1.0 s into the song; the video (2 s) outlasts the rest of it (1 s): silence pads
    info = write_video(out, _frames(40), 20, audio=wav, audio_start=1.0)
    assert info.audio_channels == 2 and info.duration == pytest.approx(2.0)
    x, rate, t0 = _decode_audio(out)
    assert x.shape[0] == 2 and rate == sr
    assert 0 <= x.shape[1] - 2 * sr < 1025
    t_click = t0 + np.argmax(np.abs(x[1]) > 0.25) / rate
    assert t_click == pytest.approx(0.25, abs=0.005)
    assert np.abs(x[:, int(1.1 * sr):]).max() < 0.01      # silence after the song's end
    # audio_duration cuts the song short
    out2 = tmp_path / "c.mp4"
    write_video(out2, _frames(40), 20, audio=wav, audio_start=0.0, audio_duration=1.0)
    x2, _, _ = _decode_audio(out2)
    assert np.abs(x2[:, int(1.05 * sr):]).max() < 0.01
    assert np.abs(x2[1]).max() < 0.05    # the click at 1.25 s was cut off


def test_unusual_rate_is_resampled(tmp_path):
    y = np.sin(2 * np.pi * 440 * np.arange(19000) / 19000).astype(np.float32) * 0.3
    info = write_video(tmp_path / "r.mp4", _frames(10), 10, audio=y, audio_rate=19000)
    assert info.audio_rate == 48000 and info.audio_samples == 48000


def test_atomic_and_refuses_overwrite(tmp_path):
    out = tmp_path / "keep.mp4"
    out.write_bytes(b"user data")
    with pytest.raises(LivedanceError, match="exists"):
        write_video(out, _frames(3), 10)

    def broken():
        yield from _frames(5)
        raise RuntimeError("renderer died")

    with pytest.raises(RuntimeError):
        write_video(out, broken(), 10, force=True)
    assert out.read_bytes() == b"user data"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.mp4"]   # no temporary left behind
    write_video(out, _frames(3), 10, force=True)
    assert probe_video(out).n_frames == 3


@pytest.mark.parametrize("kwargs, match", [
    (dict(path="nodir/x.mp4"), "does not exist"),
    (dict(path="x.avi"), "extension"),
    (dict(audio="missing.wav"), "no such file"),
    (dict(fps=0), "fps"),
    (dict(audio=np.zeros(100)), "sample rate"),
    (dict(audio=np.zeros(100), audio_rate=8000, audio_start=5.0), "past the end"),
])
def test_bad_arguments(tmp_path, monkeypatch, kwargs, match):
    monkeypatch.chdir(tmp_path)
    kw = dict(path="ok.mp4", frames=_frames(2), fps=10)
    kw.update(kwargs)
    with pytest.raises(LivedanceError, match=match):
        write_video(**kw)
    assert not (tmp_path / "ok.mp4").exists()


def test_bad_frames(tmp_path):
    with pytest.raises(LivedanceError, match="even"):
        write_video(tmp_path / "o.mp4", _frames(2, h=63), 10)
    with pytest.raises(LivedanceError, match="uint8"):
        write_video(tmp_path / "o.mp4", [np.zeros((64, 64, 3))], 10)
    with pytest.raises(LivedanceError, match="the first was"):
        write_video(tmp_path / "o.mp4", [np.zeros((64, 64, 3), np.uint8),
                                         np.zeros((32, 64, 3), np.uint8)], 10)
    with pytest.raises(LivedanceError, match="no frames"):
        write_video(tmp_path / "o.mp4", [], 10)
    assert list(tmp_path.iterdir()) == []


def test_bad_audio_file(tmp_path):
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"not a wav file at all" * 10)
    with pytest.raises(LivedanceError, match="bad.wav"):
        write_video(tmp_path / "o.mp4", _frames(2), 10, audio=bad)


def test_rendered_clip_round_trip(tmp_path):
    avatar = pytest.importorskip("livedance.sinks.render")
    from livedance.sinks import testfigure as tf

    try:
        r = avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=(320, 180))
    except LivedanceError as exc:
        pytest.skip(str(exc))
    try:
        P = tf.poses(24, fps=24.0)
        sr = 16000
        y = (0.2 * np.sin(2 * np.pi * 220 * np.arange(sr) / sr)).astype(np.float32)
        info = write_video(tmp_path / "dance.mp4", r.render_sequence(P, fps=24.0), 24.0,
                           audio=y, audio_rate=sr)
        assert info.n_frames == 24 and probe_video(tmp_path / "dance.mp4").n_frames == 24
        with av.open(str(tmp_path / "dance.mp4")) as c:
            first = next(c.decode(video=0)).to_ndarray(format="rgb24").astype(int)
        ref = r.render_sequence(P[:1], fps=24.0)
        diff = np.abs(first - next(ref).astype(int)).mean()
        assert diff < 6   # lossy, but the same picture
    finally:
        r.release()


def test_export_dance_checks_path_first_and_writes(tmp_path):
    from livedance.sinks import testfigure as tf
    from livedance.sinks.video import export_dance

    with pytest.raises(LivedanceError, match="does not exist"):
        export_dance(tmp_path / "no" / "d.mp4", tf.PARENTS, tf.poses(2), 30)
    try:
        info = export_dance(tmp_path / "d.mp4", tf.PARENTS, tf.poses(12, 30.0), 30.0,
                            names=tf.NAMES, size=(160, 90),
                            captions=lambda i: f"beat {i // 6 + 1}",
                            audio=np.zeros(16000, np.float32), audio_rate=16000)
    except LivedanceError as exc:
        if "OpenGL" in str(exc):
            pytest.skip(str(exc))
        raise
    assert info.n_frames == 12 and info.duration == pytest.approx(0.4)
    assert probe_video(tmp_path / "d.mp4").audio_samples >= 0.4 * 16000
