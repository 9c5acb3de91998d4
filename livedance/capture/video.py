"""Synchronised reading of the N camera videos (PyAV; OpenCV when PyAV cannot open a file).

The N videos of a take must have the same frame rate and the same number of frames (they are
assumed to be hardware-synchronised or trimmed to a common start, see docs/capture.md); a
mismatch is a one-line :class:`~livedance.errors.LivedanceError` naming the file.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

from livedance.errors import (
    LivedanceError,
    atomic_output,
    check_output_path,
    check_readable_file,
)


def opencv_capture(path: Path) -> cv2.VideoCapture:
    """OpenCV's reader of ``path`` (the fallback where PyAV cannot open a file), with the
    FFmpeg inside OpenCV kept quiet: its log lines on stderr would break livedance's one-line
    errors (``OPENCV_FFMPEG_LOGLEVEL``, read when OpenCV's FFmpeg backend starts; a value the
    user set is kept)."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    return cv2.VideoCapture(str(path))


@dataclass
class VideoMeta:
    """What a video's container says: ``fps`` (Hz), ``n_frames`` (0 when unknown),
    ``size`` (width, height) px."""

    path: Path
    fps: float
    n_frames: int
    size: tuple[int, int]


def probe(path: str | os.PathLike) -> VideoMeta:
    """Frame rate, frame count and size of a video, or a one-line error."""
    p = check_readable_file(path)
    try:
        with av.open(str(p)) as c:
            if not c.streams.video:
                raise LivedanceError(f"{p}: has no video stream")
            vs = c.streams.video[0]
            fps = float(vs.average_rate or vs.base_rate or vs.guessed_rate or 0)
            n = int(vs.frames or 0)
            size = (int(vs.codec_context.width), int(vs.codec_context.height))
            if size[0] <= 0 or size[1] <= 0:
                raise LivedanceError(f"{p}: not a readable video (no frame size)")
    except av.error.FFmpegError as exc:
        cap = opencv_capture(p)
        ok = cap.isOpened() and cap.read()[0]
        if not ok:
            why = getattr(exc, "strerror", None) or exc
            raise LivedanceError(f"{p}: not a readable video ({why})") from exc
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        cap.release()
    if not fps > 0:
        raise LivedanceError(f"{p}: the video does not say its frame rate")
    return VideoMeta(p, fps, max(n, 0), size)


# BT.601 limited range (16-235 luma, 16-240 chroma) -> full range, as lookup tables
_Y_LUT = np.clip(np.round((np.arange(256) - 16) * 255 / 219), 0, 255).astype(np.uint8)
_C_LUT = np.clip(np.round((np.arange(256) - 128) * 255 / 224 + 128), 0, 255).astype(np.uint8)


#: Where a 4:2:0 chroma sample sits, in luma pixels from the top-left luma pixel of its 2 x 2
#: block: ``"left"`` (MPEG-2/4, H.264 and HEVC's default), ``"center"`` (JPEG, MPEG-1).
CHROMA_SITING = {"left": (0.0, 0.5), "center": (0.5, 0.5), "topleft": (0.0, 0.0)}


def upsample_chroma(c: np.ndarray, size: tuple[int, int], siting: str = "left") -> np.ndarray:
    """A half-resolution chroma plane -> full resolution ``size`` (w, h), bilinear, with the
    samples placed where ``siting`` says they were taken (a wrong siting shifts every colour
    edge, and so every colour marker's centre, by up to half a pixel)."""
    ox, oy = CHROMA_SITING[siting]
    # inverse map: full-res pixel (x, y) reads the half-res plane at ((x - ox) / 2, (y - oy) / 2)
    M = np.array([[0.5, 0.0, -ox / 2], [0.0, 0.5, -oy / 2]])
    return cv2.warpAffine(c, M, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def yuv420_to_bgr(buf: np.ndarray, full_range: bool = False, siting: str = "left"
                  ) -> np.ndarray:
    """A planar YUV 4:2:0 frame ``(3 H / 2, W)`` uint8 (I420) -> BGR ``(H, W, 3)``.

    Chroma is upsampled bilinearly from where it was sampled (``siting``, see
    :data:`CHROMA_SITING`); OpenCV's own I420 conversion repeats each chroma sample over its
    2 x 2 block, which moves every colour edge by half a pixel.  BT.601 matrix; limited range
    (16-235) unless ``full_range``.
    """
    h = buf.shape[0] * 2 // 3
    w = buf.shape[1]
    y = buf[:h]
    u = buf[h:h + h // 4].reshape(h // 2, w // 2)
    v = buf[h + h // 4:h + h // 2].reshape(h // 2, w // 2)
    if not full_range:
        y, u, v = cv2.LUT(y, _Y_LUT), cv2.LUT(u, _C_LUT), cv2.LUT(v, _C_LUT)
    u, v = upsample_chroma(u, (w, h), siting), upsample_chroma(v, (w, h), siting)
    return cv2.cvtColor(cv2.merge([y, v, u]), cv2.COLOR_YCrCb2BGR)


def _frames_av(p: Path, threads: int) -> Iterator[np.ndarray]:
    with av.open(str(p)) as c:
        vs = c.streams.video[0]
        vs.thread_type = "AUTO" if threads != 1 else "SLICE"
        vs.codec_context.thread_count = threads
        jpeg = vs.codec_context.name in ("mjpeg", "jpeg2000", "mpeg1video")
        siting = "center" if jpeg else "left"
        for fr in c.decode(vs):
            if fr.format.name in ("yuv420p", "yuvj420p") and fr.width % 2 == 0 \
                    and fr.height % 2 == 0:
                full = fr.format.name == "yuvj420p" or fr.color_range == 2
                yield yuv420_to_bgr(fr.to_ndarray(), full, siting)
            else:
                yield fr.to_ndarray(format="bgr24")


def _frames_cv(p: Path) -> Iterator[np.ndarray]:
    cap = opencv_capture(p)
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                return
            yield img
    finally:
        cap.release()


def read_frames(path: str | os.PathLike, threads: int = 1) -> Iterator[np.ndarray]:
    """Decoded frames of a video as BGR ``(H, W, 3)`` uint8 arrays, in order.

    ``threads``: decoder threads (1 = the single-core figure of bench/capture.py).
    A decoding error mid-file raises a one-line error naming the file and the frame.
    """
    p = Path(path)
    try:
        with av.open(str(p)):
            pass
        it = _frames_av(p, threads)
    except av.error.FFmpegError:
        it = _frames_cv(p)
    k = 0
    try:
        for img in it:
            yield img
            k += 1
    except av.error.FFmpegError as exc:
        raise LivedanceError(f"{p}: cannot decode frame {k} ({exc})") from exc


@dataclass
class TakeVideos:
    """N synchronised videos of one take, checked against each other (same rate, same frame
    count, same size per view) and optionally against a calibration."""

    metas: list[VideoMeta]

    @property
    def fps(self) -> float:
        """Frame rate of the take (Hz)."""
        return self.metas[0].fps

    @property
    def n_frames(self) -> int:
        """Frames per view (0 when no container tells)."""
        return self.metas[0].n_frames

    @property
    def paths(self) -> list[Path]:
        """The videos, in camera order."""
        return [m.path for m in self.metas]

    def frames(self, threads: int = 1) -> Iterator[list[np.ndarray]]:
        """Yield one list of N BGR frames per time step.  A video that ends before the others
        (or outlasts them) is an error naming it."""
        its = [read_frames(m.path, threads) for m in self.metas]
        k = 0
        while True:
            row = [next(it, None) for it in its]
            done = [r is None for r in row]
            if all(done):
                return
            if any(done):
                short = self.metas[done.index(True)].path
                long_ = self.metas[done.index(False)].path
                raise LivedanceError(f"{short}: ends after {k} frames but {long_} goes on "
                                     f"(the videos must have the same length)")
            for m, img in zip(self.metas, row):
                if (img.shape[1], img.shape[0]) != m.size:
                    raise LivedanceError(f"{m.path}: frame {k} is {img.shape[1]}x{img.shape[0]}"
                                         f", the video says {m.size[0]}x{m.size[1]}")
            yield row
            k += 1


def open_take(paths: list[str | os.PathLike], calibration=None) -> TakeVideos:
    """Probe and cross-check the N videos of a take.

    Raises a one-line error for: an unreadable video, frame rates that differ by more than
    0.1 %, frame counts that differ (when the containers tell them), and — given a
    :class:`~livedance.capture.calib.Calibration` — a camera count or image size that does not
    match the videos.
    """
    if not paths:
        raise LivedanceError("no videos given")
    metas = [probe(p) for p in paths]
    m0 = metas[0]
    for m in metas[1:]:
        if abs(m.fps - m0.fps) > 1e-3 * m0.fps:
            raise LivedanceError(f"{m.path}: {m.fps:g} frames/s but {m0.path} is {m0.fps:g} "
                                 f"frames/s (the videos must have the same frame rate)")
        if m.n_frames and m0.n_frames and m.n_frames != m0.n_frames:
            raise LivedanceError(f"{m.path}: {m.n_frames} frames but {m0.path} has "
                                 f"{m0.n_frames} (the videos must have the same length)")
    if calibration is not None:
        where = calibration.source or "calibration"
        if len(calibration) != len(metas):
            raise LivedanceError(f"{where}: {len(calibration)} camera(s) but {len(metas)} "
                                 f"video(s) given")
        for cam, m in zip(calibration, metas):
            if tuple(cam.image_size) != tuple(m.size):
                raise LivedanceError(
                    f"{where}: camera {cam.name} is calibrated for {cam.image_size[0]}x"
                    f"{cam.image_size[1]} but {m.path} is {m.size[0]}x{m.size[1]}")
    return TakeVideos(metas)


def bgr_to_i420(img: np.ndarray, siting: str = "left", full_range: bool = False) -> np.ndarray:
    """BGR ``(H, W, 3)`` uint8 -> planar YUV 4:2:0 ``(3 H / 2, W)`` with the chroma low-pass
    filtered and sited as :func:`yuv420_to_bgr` expects (``left``: H.264's default, rows
    averaged in pairs and columns weighted 1-2-1 around the even ones; ``center``: JPEG, 2 x 2
    means), BT.601, limited range unless ``full_range``.  (OpenCV's own I420 conversion keeps
    the top-left pixel of each block, which aliases colour edges and shifts them.)"""
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb).astype(np.float32)
    y, cr, cb = ycc[..., 0], ycc[..., 1], ycc[..., 2]
    if not full_range:
        y = 16 + y * (219 / 255)
        cr, cb = 128 + (cr - 128) * (224 / 255), 128 + (cb - 128) * (224 / 255)
    h, w = y.shape
    if siting == "center":
        sub = [cv2.resize(c, (w // 2, h // 2), interpolation=cv2.INTER_AREA) for c in (cb, cr)]
    else:
        k = np.array([[1, 2, 1], [1, 2, 1]], np.float32) / 8
        sub = [cv2.filter2D(c, -1, k, anchor=(1, 0), borderType=cv2.BORDER_REPLICATE)[0::2, 0::2]
               for c in (cb, cr)]
    out = np.concatenate([p.reshape(-1) for p in [y] + sub])
    return np.clip(np.round(out), 0, 255).astype(np.uint8).reshape(h * 3 // 2, w)


def write_bgr_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float = 30.0,
                    codec: str = "libx264", crf: int = 18, force: bool = True,
                    preset: str = "veryfast", qscale: int = 3) -> int:
    """Encode BGR frames (all one even size) with PyAV, atomically: H.264 (``libx264``,
    yuv420p, left-sited chroma, quality ``crf``) or Motion JPEG (``mjpeg``, yuvj420p, centred
    chroma, quality ``qscale`` 2-31, lower is better).  Returns the number of frames written.
    Refuses to overwrite unless ``force``."""
    p = check_output_path(path, force=force)
    jpeg = codec == "mjpeg"
    fmt = "yuvj420p" if jpeg else "yuv420p"
    n = 0
    try:
        with atomic_output(p) as tmp:
            with av.open(str(tmp), mode="w") as c:
                s = None
                for img in frames:
                    if s is None:
                        h, w = img.shape[:2]
                        if w % 2 or h % 2:
                            raise LivedanceError(f"{p}: frame size {w}x{h} must be even")
                        s = c.add_stream(codec, rate=Fraction(fps).limit_denominator(1001))
                        s.width, s.height, s.pix_fmt = w, h, fmt
                        if jpeg:
                            s.codec_context.qmin = s.codec_context.qmax = int(qscale)
                        else:
                            s.options = {"crf": str(crf), "preset": preset}
                    vf = av.VideoFrame.from_ndarray(
                        bgr_to_i420(img, "center" if jpeg else "left", jpeg), format=fmt)
                    vf.pts = n
                    for pkt in s.encode(vf):
                        c.mux(pkt)
                    n += 1
                if s is None:
                    raise LivedanceError(f"{p}: no frames to write")
                for pkt in s.encode():
                    c.mux(pkt)
    except av.error.FFmpegError as exc:
        why = getattr(exc, "strerror", None) or exc
        raise LivedanceError(f"{p}: cannot write video ({why})") from exc
    return n
