"""H.264 MP4 writer with the song as an AAC track (PyAV, libx264, yuv420p).

>>> frames = renderer.render_sequence(poses, fps=60)                   # doctest: +SKIP
>>> write_video("dance.mp4", frames, fps=60, audio="song.mp3", audio_start=12.0)

The audio track is cut to exactly the length of the video (``n_frames / fps``; silence pads a
short song) and its first sample plays with the first frame.  The file is written to a
temporary name next to the target and renamed on success, so an error or an interrupt never
leaves a half-written file in place of the user's.
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from tqdm import tqdm

from livedance.data.corpus import display_label
from livedance.errors import LivedanceError, atomic_output, check_output_path, check_readable_file

__all__ = ["VideoInfo", "write_video", "probe_video", "export_dance", "VIDEO_EXTENSIONS"]

#: Containers written (all MP4-family: H.264 + AAC).
VIDEO_EXTENSIONS = (".mp4", ".m4v", ".mov")
_AAC_RATES = (96000, 88200, 64000, 48000, 44100, 32000, 24000, 22050, 16000, 12000, 11025, 8000)


@dataclass(frozen=True)
class VideoInfo:
    """What was written (or read back by :func:`probe_video`)."""

    path: Path
    n_frames: int
    fps: float
    width: int
    height: int
    duration: float                 # video length (s) = n_frames / fps
    audio_rate: int | None = None   # Hz
    audio_channels: int | None = None
    audio_samples: int | None = None  # per channel

    @property
    def audio_duration(self) -> float | None:
        if self.audio_samples is None or not self.audio_rate:
            return None
        return self.audio_samples / self.audio_rate


class _AudioSource:
    """Reads ``(channels, n)`` float32 blocks from a file or an array; zeros after the end."""

    def __init__(self, audio, start: float, duration: float | None, rate: int | None):
        self._pos = 0
        self._limit: int | None = None
        self._file = None
        self._data: np.ndarray | None = None
        if start < 0:
            raise LivedanceError(f"audio start {start:g} s must not be negative")
        if duration is not None and duration <= 0:
            raise LivedanceError(f"audio duration {duration:g} s must be positive")
        if isinstance(audio, (str, os.PathLike)):
            import soundfile as sf

            p = check_readable_file(audio)
            try:
                f = sf.SoundFile(str(p))
            except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
                reason = str(exc).split(":")[-1].strip() or "unknown format"
                raise LivedanceError(f"{p}: not a readable audio file ({reason})") from exc
            if f.frames <= 0:
                f.close()
                raise LivedanceError(f"{p}: contains no audio samples")
            self.sr = int(f.samplerate)
            first = int(round(start * self.sr))
            if first >= f.frames:
                f.close()
                raise LivedanceError(
                    f"{p}: audio start {start:g} s is past its end ({f.frames / self.sr:.2f} s)")
            f.seek(first)
            self._file, self.name = f, str(p)
            self.channels = min(int(f.channels), 2)
        else:
            if rate is None:
                raise LivedanceError("audio given as an array needs its sample rate")
            y = np.asarray(audio, dtype=np.float32)
            if y.ndim == 1:
                y = y[None, :]
            elif y.ndim == 2:
                y = y.T  # (n, channels) -> (channels, n)
            else:
                raise LivedanceError(f"audio array must be (n,) or (n, channels), got {y.shape}")
            if not np.all(np.isfinite(y)):
                raise LivedanceError("audio array contains NaN or infinite samples")
            self.sr = int(rate)
            if self.sr <= 0:
                raise LivedanceError(f"audio sample rate must be positive, got {rate}")
            first = int(round(start * self.sr))
            if first >= y.shape[1]:
                raise LivedanceError(f"audio start {start:g} s is past the end of the audio")
            self._data = y[:2, first:]
            self.channels = self._data.shape[0]
            self.name = "audio array"
        if duration is not None:
            self._limit = int(round(duration * self.sr))
        self._resampler = None
        self.out_rate = self.sr
        if self.sr not in _AAC_RATES:
            import soxr

            self.out_rate = 48000
            self._resampler = soxr.ResampleStream(self.sr, 48000, self.channels, dtype="float32")
        self._pending = np.zeros((self.channels, 0), dtype=np.float32)

    def _read_native(self, n: int) -> np.ndarray:
        if self._limit is not None:
            n_ok = max(0, min(n, self._limit - self._pos))
        else:
            n_ok = n
        got = np.zeros((self.channels, 0), dtype=np.float32)
        if n_ok > 0:
            if self._file is not None:
                import soundfile as sf

                try:
                    d = self._file.read(n_ok, dtype="float32", always_2d=True)
                except (sf.LibsndfileError, RuntimeError) as exc:
                    if self._pos == 0:
                        raise LivedanceError(f"{self.name}: audio data is corrupt "
                                             f"({exc})") from exc
                    # a cut file (already warned about by its decoding): silence from here
                    d = np.zeros((0, self.channels), np.float32)
                    self._limit = self._pos
                got = np.ascontiguousarray(d[:, : self.channels].T)
            else:
                got = self._data[:, self._pos : self._pos + n_ok]
            if not np.all(np.isfinite(got)):
                raise LivedanceError(f"{self.name}: audio contains NaN or infinite samples")
        self._pos += n
        if got.shape[1] < n:  # past the end (or the duration): silence
            got = np.concatenate([got, np.zeros((self.channels, n - got.shape[1]), np.float32)],
                                 axis=1)
        return got

    def read(self, n: int) -> np.ndarray:
        """Next ``n`` samples at :attr:`out_rate`, ``(channels, n)`` float32."""
        if self._resampler is None:
            return self._read_native(n)
        while self._pending.shape[1] < n:
            need = int((n - self._pending.shape[1]) * self.sr / self.out_rate) + 64
            y = self._resampler.resample_chunk(self._read_native(need).T).T
            self._pending = np.concatenate([self._pending, y], axis=1)
        out, self._pending = self._pending[:, :n], self._pending[:, n:]
        return np.ascontiguousarray(out)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


def _video_path(path: str | os.PathLike, force: bool) -> Path:
    """Validate an output video path: a known extension, and no overwrite without ``force``."""
    p = Path(path)
    if p.suffix.lower() not in VIDEO_EXTENSIONS:
        raise LivedanceError(
            f"{p}: unsupported video file extension '{p.suffix or '(none)'}' "
            f"(use {', '.join(VIDEO_EXTENSIONS)})")
    check_output_path(p, force=force)
    return p


def write_video(
    path: str | os.PathLike,
    frames: Iterable[np.ndarray],
    fps: float = 60.0,
    audio: str | os.PathLike | np.ndarray | None = None,
    audio_rate: int | None = None,
    audio_start: float = 0.0,
    audio_duration: float | None = None,
    force: bool = False,
    crf: int = 20,
    preset: str = "superfast",
    audio_bitrate: int = 160_000,
    progress: Callable[[int], None] | None = None,
    threaded: bool = True,
) -> VideoInfo:
    """Encode RGB frames ``(H, W, 3)`` uint8 at ``fps`` into an H.264/AAC MP4 at ``path``.

    Parameters
    ----------
    frames: iterable of frames, all the same even size (H.264 yuv420p needs even W and H).
        Each frame is copied before the next is requested (a renderer's reused buffer is fine).
    audio: a sound file (any libsndfile format: wav, flac, ogg, mp3…), or an array ``(n,)`` /
        ``(n, channels)`` float in [-1, 1] with ``audio_rate`` (Hz); ``None`` writes no track.
    audio_start, audio_duration: seconds into the audio where the video starts, and how much
        of it to use (default: as much as the video lasts); the track always lasts exactly as
        long as the video (silence after the end of the audio).
    force: overwrite an existing ``path``.
    crf, preset: x264 quality (lower = better, 18–28 sensible) and speed preset.
    progress: called with the number of frames written so far.
    threaded: encode in a worker thread while the caller produces the next frame.

    Returns the :class:`VideoInfo` of the written file.
    """
    import av
    import cv2

    p = _video_path(path, force)
    if not (0 < fps <= 1000):
        raise LivedanceError(f"fps must be in (0, 1000], got {fps:g}")
    rate = Fraction(fps).limit_denominator(1001)
    src = _AudioSource(audio, audio_start, audio_duration, audio_rate) if audio is not None \
        else None

    n_written = 0
    size: tuple[int, int] | None = None
    audio_done = 0
    try:
        with atomic_output(p) as tmp:
            container = av.open(str(tmp), mode="w", format="mp4")
            try:
                vs = None
                ast = None
                if src is not None:
                    ast = container.add_stream("aac", rate=src.out_rate)
                    ast.layout = "stereo" if src.channels == 2 else "mono"
                    ast.bit_rate = audio_bitrate
                    layout = ast.layout.name

                def push_audio(upto: int) -> None:
                    nonlocal audio_done
                    while audio_done < upto:
                        k = min(1024, upto - audio_done)
                        blk = src.read(k)
                        af = av.AudioFrame.from_ndarray(blk, format="fltp", layout=layout)
                        af.sample_rate = src.out_rate
                        af.pts = audio_done
                        af.time_base = Fraction(1, src.out_rate)
                        for pkt in ast.encode(af):
                            container.mux(pkt)
                        audio_done += k

                def encode(img: np.ndarray, i: int) -> None:
                    # RGB -> YUV 4:2:0 (BT.601, limited range, as tagged on the stream) with
                    # OpenCV: ~10x faster than libswscale's default path here
                    vf = av.VideoFrame.from_ndarray(cv2.cvtColor(img, cv2.COLOR_RGB2YUV_I420),
                                                    format="yuv420p")
                    vf.pts = i
                    vf.time_base = 1 / rate
                    for pkt in vs.encode(vf):
                        container.mux(pkt)
                    if ast is not None:
                        push_audio(int(round((i + 1) / rate * src.out_rate)) // 1024 * 1024)

                q: queue.Queue = queue.Queue(maxsize=3)
                failure: list[BaseException] = []

                def worker() -> None:
                    while True:
                        item = q.get()
                        if item is None:
                            return
                        if failure:
                            continue
                        try:
                            encode(*item)
                        except BaseException as exc:  # noqa: BLE001 - re-raised by the caller
                            failure.append(exc)

                th = None
                for i, fr in enumerate(frames):
                    img = np.asarray(fr)
                    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                        raise LivedanceError(
                            f"{p}: frame {i} must be an (H, W, 3) uint8 RGB array, got "
                            f"{img.shape} {img.dtype}")
                    if size is None:
                        h, w = img.shape[:2]
                        if w % 2 or h % 2:
                            raise LivedanceError(
                                f"{p}: frame size {w}x{h} must be even for H.264 yuv420p")
                        size = (w, h)
                        vs = container.add_stream("libx264", rate=rate)
                        vs.width, vs.height, vs.pix_fmt = w, h, "yuv420p"
                        vs.options = {
                            "crf": str(crf), "preset": preset,
                            "x264-params": "colorprim=smpte170m:transfer=smpte170m:"
                                           "colormatrix=smpte170m:range=tv",
                        }
                        if threaded:
                            th = threading.Thread(target=worker, daemon=True)
                            th.start()
                    elif img.shape[:2] != (size[1], size[0]):
                        raise LivedanceError(
                            f"{p}: frame {i} is {img.shape[1]}x{img.shape[0]}, "
                            f"the first was {size[0]}x{size[1]}")
                    if th is not None:
                        if failure:
                            break
                        q.put((img.copy(), i))
                    else:
                        encode(img, i)
                    n_written = i + 1
                    if progress is not None:
                        progress(n_written)
                if th is not None:
                    q.put(None)
                    th.join()
                    if failure:
                        raise failure[0]
                if size is None:
                    raise LivedanceError(f"{p}: no frames to write")
                for pkt in vs.encode():
                    container.mux(pkt)
                if ast is not None:
                    push_audio(int(round(n_written / rate * src.out_rate)))
                    for pkt in ast.encode():
                        container.mux(pkt)
            finally:
                if th is not None and th.is_alive():
                    q.put(None)
                    th.join()
                container.close()
                if src is not None:
                    src.close()
    except LivedanceError:
        raise
    except (av.error.FFmpegError, OSError) as exc:
        raise LivedanceError(f"{p}: cannot write video ({exc})") from exc
    return VideoInfo(
        p, n_written, float(rate), size[0], size[1], float(n_written / rate),
        src.out_rate if src else None, src.channels if src else None,
        audio_done if src else None)


def probe_video(path: str | os.PathLike, decode_audio: bool = True) -> VideoInfo:
    """Read a video back: frame count (decoded), fps, size, and the audio samples decoded."""
    import av

    p = check_readable_file(path)
    try:
        with av.open(str(p)) as c:
            vs = c.streams.video[0]
            n = sum(1 for _ in c.decode(vs))
            fps = float(vs.average_rate or vs.base_rate or 0)
            w, h = vs.codec_context.width, vs.codec_context.height
        rate = chans = samples = None
        if decode_audio:
            with av.open(str(p)) as c:
                if c.streams.audio:
                    a = c.streams.audio[0]
                    rate, chans = a.codec_context.sample_rate, a.codec_context.channels
                    samples = sum(fr.samples for fr in c.decode(a))
    except av.error.FFmpegError as exc:
        raise LivedanceError(f"{p}: not a readable video ({exc})") from exc
    except IndexError as exc:
        raise LivedanceError(f"{p}: has no video stream") from exc
    return VideoInfo(p, n, fps, w, h, n / fps if fps else 0.0, rate, chans, samples)


def export_dance(
    path: str | os.PathLike,
    parents,
    poses,
    fps: float = 60.0,
    names=None,
    audio: str | os.PathLike | np.ndarray | None = None,
    audio_rate: int | None = None,
    audio_start: float = 0.0,
    captions=None,
    size: tuple[int, int] = (1280, 720),
    style=None,
    camera=None,
    floor_y: float | None = 0.0,
    force: bool = False,
    progress: Callable[[int], None] | None = None,
    **video_kw,
) -> VideoInfo:
    """Render joint positions with the mannequin and write them as an MP4 with the song.

    ``poses``: ``(T, J, 3)`` array or an iterable of ``(J, 3)`` joint positions (m, Y up) at
    ``fps``; ``captions``: per-frame strings or a function of the frame index (e.g. current
    figure and beat).  Other arguments as :class:`~livedance.sinks.render.AvatarRenderer` and
    :func:`write_video`.  The output path is checked before anything is rendered.
    """
    from livedance.sinks.render import AvatarRenderer

    p = _video_path(path, force)
    r = AvatarRenderer(parents, names, size=size, style=style, camera=camera, floor_y=floor_y)
    try:
        return write_video(p, r.render_sequence(poses, fps, captions=captions), fps,
                           audio=audio, audio_rate=audio_rate, audio_start=audio_start,
                           force=force, progress=progress, **video_kw)
    finally:
        r.release()


def export_motion(out: str | os.PathLike, motion, skeleton, beats: np.ndarray,
                  beat_in_bar: np.ndarray, audio, size: tuple[int, int], force: bool,
                  caption: bool = True, progress: bool = False) -> int:
    """Render a song's dance as an MP4 with its audio, captioned with the figure and the beat.

    Parameters
    ----------
    out : path
        The ``.mp4`` to write.
    motion : Motion
        The dance (pose frames at ``motion.fps`` from song time ``motion.t0``).
    skeleton : Skeleton
    beats : ndarray, shape (n,)
        The song's beat times, s.
    beat_in_bar : ndarray of int, shape (n,)
        Their bar positions (1 = downbeat).
    audio : path or ndarray
        The song (from ``motion.t0``).
    size : (int, int)
        Video width and height.
    force : bool
        Overwrite ``out``.
    caption : bool
        Caption each frame with the figure and the beat in the bar.
    progress : bool
        A tqdm bar on stderr.

    Returns
    -------
    int
        Frames written.
    """
    poses = skeleton.fk(motion.angles)
    bar, n_b = np.asarray(beat_in_bar), len(beats)

    def caption_of(i: int) -> str:
        k = int(np.floor(motion.beat[i] + 1e-6))
        pos = int(bar[k]) if 0 <= k < n_b else (k % max(1, int(bar.max()))) + 1
        return f"{display_label(str(motion.labels[i]))}   beat {pos}"

    kw = dict(fps=motion.fps, names=skeleton.names, audio=audio, audio_start=motion.t0,
              captions=caption_of if caption else None, size=size, force=force)
    if not progress:
        export_dance(out, skeleton.parents, poses, **kw)
        return len(poses)
    with tqdm(total=len(poses), desc="rendering", unit="frame", leave=False) as pbar:
        export_dance(out, skeleton.parents, poses, progress=lambda n: pbar.update(n - pbar.n),
                     **kw)
    return len(poses)
