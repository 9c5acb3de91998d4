"""Decoding: formats, resampling, streaming with constant memory, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from livedance.audio.io import audio_info, load_audio, mp3_is_truncated, stream_audio
from livedance.errors import LivedanceError

SR = 44100


def _tone(seconds=2.0, sr=SR, stereo=False):
    t = np.arange(int(seconds * sr)) / sr
    y = 0.5 * np.sin(2 * np.pi * 440 * t)
    if stereo:
        return np.stack([y, 0.5 * y], axis=1).astype(np.float32)
    return y.astype(np.float32)


@pytest.mark.parametrize(
    "ext,fmt,subtype",
    [("wav", "WAV", "PCM_16"), ("flac", "FLAC", "PCM_16"), ("ogg", "OGG", "VORBIS"),
     ("mp3", "MP3", "MPEG_LAYER_III")],
)
def test_decode_formats(tmp_path, ext, fmt, subtype):
    path = tmp_path / f"x.{ext}"
    sf.write(path, _tone(stereo=True), SR, format=fmt, subtype=subtype)
    y, sr = load_audio(path)
    assert sr == SR and y.dtype == np.float32 and y.ndim == 1
    assert abs(len(y) - 2 * SR) < 0.06 * SR  # lossy codecs pad a little
    # mono mix of (y, 0.5 y) has amplitude 0.375; lossy codecs keep it within a few percent
    assert 0.33 < np.sqrt(2) * y[SR // 4 : SR].std() < 0.42
    spec = np.abs(np.fft.rfft(y[:SR]))
    assert abs(np.argmax(spec) * SR / SR - 440) < 2  # the tone survives decoding
    info = audio_info(path)
    assert info.channels == 2 and info.samplerate == SR


def test_resample_and_offset(tmp_path):
    path = tmp_path / "x.wav"
    sf.write(path, _tone(3.0), SR)
    y, sr = load_audio(path, sr=22050, offset=1.0, duration=1.0)
    assert sr == 22050 and abs(len(y) - 22050) <= 1
    spec = np.abs(np.fft.rfft(y))
    assert abs(np.argmax(spec) * 22050 / len(y) - 440) < 2


@pytest.mark.parametrize("block", [1, 333, 1024, 10000])
def test_stream_equals_load_without_resampling(tmp_path, block):
    path = tmp_path / "x.flac"
    y0 = (np.random.default_rng(0).standard_normal(SR) * 0.1).astype(np.float32)
    sf.write(path, y0, SR, subtype="PCM_24")
    whole, _ = load_audio(path)
    blocks = list(stream_audio(path, block_size=block))
    assert all(len(b) == block for b in blocks[:-1])
    np.testing.assert_array_equal(np.concatenate(blocks), whole)


def test_stream_with_resampling_close_to_load(tmp_path):
    path = tmp_path / "x.wav"
    sf.write(path, _tone(2.0), SR)
    whole, _ = load_audio(path, sr=16000)
    streamed = np.concatenate(list(stream_audio(path, sr=16000, block_size=512)))
    assert abs(len(streamed) - len(whole)) <= 2
    n = min(len(whole), len(streamed)) - 200
    assert np.max(np.abs(streamed[200:n] - whole[200:n])) < 1e-3


def test_stream_reads_incrementally(tmp_path, monkeypatch):
    """Streaming never asks the decoder for more than a block's worth at a time."""
    path = tmp_path / "long.wav"
    sf.write(path, np.zeros(SR * 20, dtype=np.float32), SR)
    sizes = []
    orig = sf.SoundFile.read

    def spy(self, frames=-1, *a, **k):
        sizes.append(frames)
        return orig(self, frames, *a, **k)

    monkeypatch.setattr(sf.SoundFile, "read", spy)
    for _ in stream_audio(path, block_size=2048):
        pass
    assert sizes and max(sizes) <= 4096 and -1 not in sizes


def _mp3_bytes(tmp_path):
    path = tmp_path / "ok.mp3"
    sf.write(path, _tone(3.0), SR, format="MP3")
    return path, path.read_bytes()


def test_bad_inputs(tmp_path):
    cases = {}
    cases["missing"] = tmp_path / "nope.mp3"
    (tmp_path / "text.mp3").write_text("this is not audio\n" * 20)
    cases["text"] = tmp_path / "text.mp3"
    sf.write(tmp_path / "zero.wav", np.zeros(0, dtype=np.float32), SR)
    cases["zero"] = tmp_path / "zero.wav"
    (tmp_path / "x.xyz").write_bytes(b"\0" * 100)
    cases["unsupported"] = tmp_path / "x.xyz"
    (tmp_path / "empty.flac").write_bytes(b"")
    cases["empty"] = tmp_path / "empty.flac"
    cases["dir"] = tmp_path
    expect = {"missing": "no such file", "text": "not a readable mp3", "zero": "no audio",
              "unsupported": "unsupported audio format", "empty": "empty",
              "dir": "directory"}
    for name, path in cases.items():
        with pytest.raises(LivedanceError) as ei:
            load_audio(path)
        msg = str(ei.value)
        assert expect[name] in msg and "\n" not in msg, (name, msg)
        assert str(path) in msg, (name, msg)
        with pytest.raises(LivedanceError):
            list(stream_audio(path))


def test_truncated_mp3_allowed_with_warning(tmp_path):
    _, good = _mp3_bytes(tmp_path)
    p = tmp_path / "cut.mp3"
    p.write_bytes(good[: len(good) // 2 + 7])
    assert mp3_is_truncated(p)
    assert not mp3_is_truncated(tmp_path / "ok.mp3")
    with pytest.warns(UserWarning, match="cut short"):
        y, sr = load_audio(p, allow_truncated=True)
    assert 1.0 < len(y) / sr < 2.0
    with pytest.raises(LivedanceError, match="cut short"):
        load_audio(p, allow_truncated=False)


def test_corpus_features_accept_truncated_mp3(tmp_path, monkeypatch):
    """Features of a song whose mp3 is cut short (ChoreoNet's T/7) decode up to the cut, with
    a warning; in strict mode it is refused."""
    from livedance.learn.features import many_song_features, song_features

    monkeypatch.setenv("LIVEDANCE_CACHE", str(tmp_path / "cache"))
    _, good = _mp3_bytes(tmp_path)
    p = tmp_path / "cut.mp3"
    p.write_bytes(good[: len(good) // 2 + 7])
    monkeypatch.setenv("LIVEDANCE_STRICT", "1")
    with pytest.raises(LivedanceError, match="cut short.*--strict"):
        song_features(p, ("mfcc",))
    monkeypatch.delenv("LIVEDANCE_STRICT")
    with pytest.warns(UserWarning, match="cut short"):
        (f,) = many_song_features([p], ("mfcc",), n_jobs=1)
    assert f["mfcc"].shape[1] == 39 and 100 < len(f["mfcc"]) < 200
