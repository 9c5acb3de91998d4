"""The multicamera marker tracker of thesis §3.1.2 (Fig. 3.2), as a streaming stage.

Per frame (a set of N synchronised images):

1. each marker's Kalman filter predicts its 3D position; projected into every view, the
   prediction centres the marker's search window ``w_m`` there, sized by the projected
   prediction uncertainty and the marker's apparent radius (the first frame uses the labels);
2. in every window, the pixels within the Mahalanobis threshold of the marker's (Cr, Cb)
   Gaussian are the candidates; enough of them make the marker visible in that view, at their
   mean (:mod:`livedance.capture.colour`);
3. a marker visible in two or more views is triangulated (linear least squares refined by
   reprojection error, outlier views dropped, :mod:`livedance.capture.triangulate`) and, if the
   point is consistent with the prediction (within ``gate_sigmas``) and not on top of another
   marker (two markers cannot be in one place), it updates the filter, which smooths it;
   before that, the placed markers are checked against the learnt lengths of their body
   segments (:mod:`livedance.capture.segments`): a marker whose distances to its segment
   neighbours break them is tried again without each of its views (a view's detection may be
   the wrong blob) and, if no subset of views places it consistently, it is *flagged* and
   treated as not seen; a lost marker is taken back only where it keeps its segments, and a
   marker not seen is kept at its segment lengths from its seen neighbours;
4. a marker seen in fewer than two views is carried by the prediction, flagged
   :data:`PREDICTED`, its velocity fading (``gap_tau``), for at most ``max_gap`` seconds; then
   it is :data:`LOST` (no position) until two views see it again, its windows staying at the
   last position and growing.

Label sets after the first (corrections, :mod:`livedance.capture.labels`) restart the named
markers' tracks from the given pixels at their frame.

:class:`MarkerTracker` follows madmom's OnlineProcessor habit: :meth:`~MarkerTracker.
process_online` takes one time step's N images and returns that frame's
:class:`FrameResult`; :meth:`~MarkerTracker.finish` returns the whole take's
:class:`TrackResult`; :meth:`~MarkerTracker.process` runs a whole take;
:meth:`~MarkerTracker.reset` starts a new take.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from itertools import combinations

import numpy as np

from livedance.capture.calib import Calibration
from livedance.capture.colour import ColourModel, detect_crcb, learn_colours, to_crcb
from livedance.capture.kalman import KalmanBank
from livedance.capture.labels import Labels, check_labels
from livedance.capture.markers import JOINT_SEGMENTS
from livedance.capture.segments import SegmentCheck
from livedance.capture.triangulate import Rig, Triangulated, triangulate, triangulate_many
from livedance.errors import LivedanceError

#: Marker states per frame.
TRACKED, PREDICTED, LOST = 0, 1, 2
STATE_NAMES = {TRACKED: "tracked", PREDICTED: "predicted", LOST: "lost"}


@dataclass
class FrameResult:
    """One frame of tracking (M markers, N views).

    Attributes
    ----------
    frame : int, frame index in the take
    xyz : ndarray, shape (M, 3), metres, calibration world frame: the filtered position
        (tracked), the prediction (predicted) or NaN (lost)
    state : ndarray of int8, shape (M,), :data:`TRACKED`, :data:`PREDICTED` or :data:`LOST`
    n_views : ndarray, shape (M,), views used by the triangulation
    residual_px : ndarray, shape (M,), RMS reprojection error of the triangulation (NaN if none)
    obs : ndarray, shape (M, N, 2), px, detected marker centres (NaN where not visible)
    counts : ndarray, shape (M, N), candidate pixels kept per view
    used : ndarray of bool, shape (M, N), views the triangulation kept
    windows : ndarray of int, shape (M, N, 4), search windows ``(x0, y0, x1, y1)`` (half-open)
    predicted : ndarray, shape (M, 3), metres, the prediction that placed the windows
    measured : ndarray, shape (M, 3), metres, the triangulated position before the filter
        smoothed it (NaN where the marker was not triangulated)
    flagged : ndarray of bool, shape (M,), markers placed by their views but set aside by the
        segment-length check (their state is then predicted or lost)
    masks : list of M lists of N candidate masks (window-sized uint8), only with
        ``keep_masks=True`` (for the review drawing)
    """

    frame: int
    xyz: np.ndarray
    state: np.ndarray
    n_views: np.ndarray
    residual_px: np.ndarray
    obs: np.ndarray
    counts: np.ndarray
    used: np.ndarray
    windows: np.ndarray
    predicted: np.ndarray
    measured: np.ndarray
    flagged: np.ndarray
    masks: list | None = None


@dataclass
class TrackResult:
    """A tracked take: :class:`FrameResult` fields stacked over T frames (``xyz`` (T, M, 3),
    ``state`` (T, M), ...), the marker ``names`` and the frame rate ``fps``."""

    names: list[str]
    fps: float
    xyz: np.ndarray
    state: np.ndarray
    n_views: np.ndarray
    residual_px: np.ndarray
    obs: np.ndarray
    counts: np.ndarray
    used: np.ndarray
    windows: np.ndarray
    predicted: np.ndarray
    measured: np.ndarray
    flagged: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Frames in the take."""
        return int(self.xyz.shape[0])

    def gaps(self, m: int) -> list[tuple[int, int, int]]:
        """Runs of non-tracked frames of marker ``m``: ``(start, end, state)`` with state
        :data:`PREDICTED` for a run that was carried throughout, :data:`LOST` otherwise."""
        s = self.state[:, m]
        out, i, n = [], 0, len(s)
        while i < n:
            if s[i] == TRACKED:
                i += 1
                continue
            j = i
            while j < n and s[j] != TRACKED:
                j += 1
            out.append((i, j, LOST if np.any(s[i:j] == LOST) else PREDICTED))
            i = j
        return out

    def summary(self) -> list[dict]:
        """Per marker: % of frames tracked / predicted / lost, the longest predicted run (s),
        the mean number of views, the median reprojection residual (px) and the frames the
        segment-length check set aside (``flagged``, count)."""
        rows = []
        T = max(self.n_frames, 1)
        for m, name in enumerate(self.names):
            s = self.state[:, m]
            runs = [b - a for a, b, _ in self.gaps(m)]
            pred_runs = []
            cur = 0
            for v in s:
                cur = cur + 1 if v == PREDICTED else 0
                pred_runs.append(cur)
            r = self.residual_px[:, m]
            rows.append({
                "marker": name,
                "tracked_pct": round(100.0 * float(np.mean(s == TRACKED)), 2) if len(s) else 0.0,
                "predicted_pct": (round(100.0 * float(np.mean(s == PREDICTED)), 2) if len(s)
                                  else 0.0),
                "lost_pct": round(100.0 * float(np.mean(s == LOST)), 2) if len(s) else 0.0,
                "longest_predicted_s": round(max(pred_runs, default=0) / self.fps, 3),
                "longest_gap_s": round(max(runs, default=0) / self.fps, 3),
                "mean_views": round(float(np.mean(self.n_views[:, m])), 2) if T else 0.0,
                "median_residual_px": (round(float(np.nanmedian(r)), 3)
                                       if np.any(np.isfinite(r)) else None),
                "flagged": int(np.count_nonzero(self.flagged[:, m])),
            })
        return rows


#: the :class:`FrameResult` fields a :class:`TrackResult` holds stacked over its frames
STACKED = tuple(f.name for f in fields(FrameResult) if f.name not in ("frame", "masks"))


def _stack(frames: list[FrameResult], names: list[str], fps: float, n_views: int
           ) -> TrackResult:
    m = len(names)
    if not frames:
        z = np.zeros
        return TrackResult(names, fps, z((0, m, 3)), z((0, m), np.int8), z((0, m), int),
                           z((0, m)), z((0, m, n_views, 2)), z((0, m, n_views), int),
                           z((0, m, n_views), bool), z((0, m, n_views, 4), int),
                           z((0, m, 3)), z((0, m, 3)), z((0, m), bool))
    return TrackResult(names, fps, **{k: np.stack([getattr(f, k) for f in frames])
                                      for k in STACKED})


class MarkerTracker:
    """Track labelled colour markers through N synchronised views (thesis §3.1).

    Parameters
    ----------
    calibration : :class:`~livedance.capture.calib.Calibration` of the N cameras
    labels : :class:`~livedance.capture.labels.Labels`, the first set starts the tracking
    fps : float, frame rate of the videos, Hz
    threshold : float, Mahalanobis distance below which a pixel is a marker candidate
    min_pixels : int, candidates needed for a marker to be visible in a view
    max_area : float, a blob larger than this many times a marker's expected area is not the
        marker (clothing or background of its colour; motion blur spreads a marker ~2-3x)
    label_radius : float, px, neighbourhood of a labelled pixel the colour is learnt from
    max_surround : float, a view's colour learnt at a label that also takes in more than this
        fraction of the label's surroundings is not used (that view gets the mean of the other
        views' colours; see :func:`~livedance.capture.colour.learn_colours`); 1 uses every one
    min_colour_std : float, floor on the colour standard deviation (Cr/Cb units)
    marker_radius : float, m, physical radius of a marker (sizes the windows and blobs)
    window_sigmas : float, search windows cover this many predicted standard deviations
    min_window, max_window : int, px, bounds on a search window's half-size
    max_residual_px : float, px, a view with a larger reprojection error is an outlier
    gate_sigmas : float, a triangulated point further than this from the prediction (in
        predicted standard deviations) is rejected
    gate2_sigmas : float, the same for a point seen in two views only (an error along their
        epipolar line leaves no reprojection residual)
    two_view_noise : float, a two-view point's measurement noise is this many ``meas_std``
    max_gap : float, s, longest gap carried by the prediction before a marker is lost
    accel_std, meas_std : Kalman process (m/s²) and measurement (m) noise
    gap_tau : float, s, time constant with which a carried marker's velocity fades
    disc : float, the centre of a marker's blob settles by mean shift over the candidates
        within this many apparent marker radii (+1 px); 0 takes the mean of the whole blob
    confirm_m : float, m, a lost marker is taken back when two consecutive frames place it
        within this distance of each other
    normalise : float, chrominance divided by luma when > 0 (the darkest luma divided by; see
        :func:`~livedance.capture.colour.to_crcb`); 0 is the thesis' plain (Cr, Cb)
    segments : sequence of ``(name_a, name_b, tolerance_m)``, marker pairs on one body segment
        whose distance is checked (:class:`~livedance.capture.segments.SegmentCheck`); None is
        :data:`~livedance.capture.markers.JOINT_SEGMENTS` (its pairs among the labelled
        names), ``()`` turns the check off
    segment_tol : float, the tolerances of ``segments`` are multiplied by this
    segment_frames : int, a pair's length is learnt as the median over its first this many
        frames with both markers seen in three or more views
    segment_pull : bool, a marker carried by its prediction (or lost) whose distance to a seen
        segment neighbour leaves the tolerance is moved onto the learnt length
        (:meth:`~livedance.capture.segments.SegmentCheck.pull`), which keeps its windows where
        it can be
    keep_masks : bool, return candidate masks with each frame (for the review drawing)

    Attributes
    ----------
    colours_ : :class:`~livedance.capture.colour.ColourModel`, learnt at the first label frame
    names_ : list of marker names
    """

    def __init__(self, calibration: Calibration, labels: Labels, fps: float,
                 threshold: float = 3.0, min_pixels: int = 4, max_area: float = 6.0,
                 label_radius: float = 3.0, max_surround: float = 0.15,
                 min_colour_std: float = 2.0, marker_radius: float = 0.02,
                 window_sigmas: float = 3.0, min_window: int = 6, max_window: int = 48,
                 max_residual_px: float = 3.0, gate_sigmas: float = 6.0,
                 gate2_sigmas: float = 6.0, two_view_noise: float = 3.0, max_gap: float = 0.5,
                 accel_std: float = 25.0, meas_std: float = 0.003, gap_tau: float = 0.15,
                 disc: float = 1.5, confirm_m: float = 0.15, normalise: float = 0.0,
                 segments: Sequence[tuple[str, str, float]] | None = None,
                 segment_tol: float = 1.0, segment_frames: int = 15,
                 segment_pull: bool = True,
                 keep_masks: bool = False):
        self.calibration = calibration
        self.labels = labels
        self.fps = float(fps)
        self.threshold = threshold
        self.min_pixels = min_pixels
        self.max_area = max_area
        self.label_radius = label_radius
        self.max_surround = max_surround
        self.min_colour_std = min_colour_std
        self.marker_radius = marker_radius
        self.window_sigmas = window_sigmas
        self.min_window = min_window
        self.max_window = max_window
        self.max_residual_px = max_residual_px
        self.gate_sigmas = gate_sigmas
        self.gate2_sigmas = gate2_sigmas
        self.two_view_noise = two_view_noise
        self.max_gap = max_gap
        self.accel_std = accel_std
        self.meas_std = meas_std
        self.gap_tau = gap_tau
        self.disc = disc
        self.confirm_m = confirm_m
        self.normalise = normalise
        self.segment_pull = segment_pull
        self.keep_masks = keep_masks
        if not fps > 0:
            raise LivedanceError(f"frame rate must be positive, got {fps}")
        check_labels(labels, [c.image_size for c in calibration])
        self.names_ = list(labels.names)
        self.rig = Rig.from_calibration(calibration)
        self.segments_ = SegmentCheck(self.names_,
                                      JOINT_SEGMENTS if segments is None else segments,
                                      segment_tol, segment_frames)
        self.reset()

    # -----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new take (the colour models are learnt again at the first label frame)."""
        m = len(self.names_)
        self.t = 0
        self.kf = KalmanBank(m, 1.0 / self.fps, self.accel_std, self.meas_std)
        self.gap = np.zeros(m, int)
        self.lost = np.zeros(m, bool)
        self.pending = np.full((m, 3), np.nan)
        self.colours_: ColourModel | None = None
        self.segments_.reset()
        self._frames: list[FrameResult] = []

    @property
    def max_gap_frames(self) -> int:
        """The longest gap carried by the prediction, in frames."""
        return int(np.floor(self.max_gap * self.fps + 1e-9))

    def _normalise(self, obs: np.ndarray) -> np.ndarray:
        """Pixels ``(M, N, 2)`` -> normalised coordinates (NaN kept)."""
        out = np.full(obs.shape, np.nan)
        for v, cam in enumerate(self.calibration):
            ok = np.all(np.isfinite(obs[:, v]), axis=1)
            if ok.any():
                out[ok, v] = cam.normalise(obs[ok, v])
        return out

    def _windows(self, centres: np.ndarray, X: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """Search windows ``(M, N, 4)`` around pixel ``centres`` (M, N, 2) for markers at ``X``
        (M, 3) with position std ``sigma`` (M,) m; empty where the marker is out of view."""
        M, N = centres.shape[:2]
        win = np.zeros((M, N, 4), int)
        for v, cam in enumerate(self.calibration):
            w, h = cam.image_size
            z = cam.to_camera(X)[:, 2]
            ok = np.isfinite(centres[:, v, 0]) & (z > 0.05)
            zs = np.where(ok, z, 1.0)
            half = (cam.focal * (1.5 * self.marker_radius + self.window_sigmas * sigma) / zs
                    + 2.0)
            half = np.clip(half, self.min_window, self.max_window)
            c = np.where(ok[:, None], centres[:, v], 0.0)
            x0 = np.clip(np.floor(c[:, 0] - half), 0, w).astype(int)
            x1 = np.clip(np.ceil(c[:, 0] + half) + 1, 0, w).astype(int)
            y0 = np.clip(np.floor(c[:, 1] - half), 0, h).astype(int)
            y1 = np.clip(np.ceil(c[:, 1] + half) + 1, 0, h).astype(int)
            win[:, v] = np.where(ok[:, None], np.stack([x0, y0, x1, y1], 1), 0)
        return win

    def _project(self, X: np.ndarray) -> np.ndarray:
        return reproject(self.calibration, X)

    def _start(self, images: list[np.ndarray]) -> None:
        lab = self.labels.initial_array()
        X0 = self._triangulate_labels(lab, self.labels.initial.frame, strict=True)
        r_px = np.stack([cam.focal * self.marker_radius
                         / np.maximum(cam.to_camera(X0)[:, 2], 0.05)
                         for cam in self.calibration], axis=1)
        self.colours_ = learn_colours(images, lab, self.label_radius, self.min_colour_std,
                                      self.names_, self.normalise, self.max_surround,
                                      self.threshold, r_px)
        self.kf.start(np.arange(len(self.names_)), X0)

    def _triangulate_labels(self, pix: np.ndarray, frame: int, strict: bool) -> np.ndarray:
        xn = self._normalise(pix)
        X = np.full((len(pix), 3), np.nan)
        tol = max(4.0 * self.max_residual_px, 8.0)
        where = self.labels.source or "labels"
        for i in range(len(pix)):
            tr = triangulate(self.rig, xn[i], tol)
            labelled = np.all(np.isfinite(pix[i]), axis=1)
            if strict and not np.all(np.isfinite(tr.X)):
                raise LivedanceError(
                    f"{where}: the labelled pixels of marker {self.names_[i]} at frame {frame} "
                    f"do not meet in 3D (reprojection error over {tol:g} px): check the clicks "
                    f"and that the calibration matches the videos")
            if strict and np.any(labelled & ~tr.used):
                v = int(np.nonzero(labelled & ~tr.used)[0][0])
                raise LivedanceError(
                    f"{where}: the labelled pixel of marker {self.names_[i]} in view {v} at frame "
                    f"{frame} does not meet the other views' in 3D (reprojection error over "
                    f"{tol:g} px): check that click")
            X[i] = tr.X
        return X

    # -----------------------------------------------------------------------------------------
    def process_online(self, images: list[np.ndarray]) -> FrameResult:
        """Track one frame: ``images`` are the N views' BGR ``(H, W, 3)`` uint8 frames.

        Frames before the first label set's frame come back with every marker :data:`LOST`.
        """
        N, M = len(self.calibration), len(self.names_)
        if len(images) != N:
            raise LivedanceError(f"{N} cameras but {len(images)} images given for frame {self.t}")
        if self.t == 0:
            for cam, img in zip(self.calibration, images):
                if (img.shape[1], img.shape[0]) != tuple(cam.image_size):
                    raise LivedanceError(
                        f"camera {cam.name} is calibrated for {cam.image_size[0]}x"
                        f"{cam.image_size[1]} but its images are {img.shape[1]}x{img.shape[0]}")
        k = self.t
        self.t += 1
        f0 = self.labels.initial.frame
        nanM = np.full((M, 3), np.nan)
        if k < f0:
            fr = FrameResult(k, nanM, np.full(M, LOST, np.int8), np.zeros(M, int),
                             np.full(M, np.nan), np.full((M, N, 2), np.nan),
                             np.zeros((M, N), int), np.zeros((M, N), bool),
                             np.zeros((M, N, 4), int), nanM.copy(), nanM.copy(),
                             np.zeros(M, bool))
            self._frames.append(fr)
            return fr
        restart = np.zeros(M, bool)
        if k == f0:
            self._start(images)
            pred = self.kf.position
            sigma = np.full(M, 2.0 * self.marker_radius)
            centres = self._project(pred)
            lab = self.labels.initial_array()
            has = np.all(np.isfinite(lab), axis=2)
            centres[has] = lab[has]
        else:
            pred, sigma = self.kf.predict()
            centres = self._project(pred)
        corr = self.labels.corrections.get(k)
        if corr is not None:
            idx = [self.names_.index(n) for n in corr.pixels]
            pix = np.stack([corr.pixels[n] for n in corr.pixels])
            Xc = self._triangulate_labels(pix, k, strict=False)
            ok = np.all(np.isfinite(Xc), axis=1)
            for j, i in enumerate(idx):
                if not ok[j]:
                    continue
                restart[i] = True
                self.kf.start([i], Xc[j][None])
                pred[i] = Xc[j]
                sigma[i] = 2.0 * self.marker_radius
                centres[i] = self._project(Xc[j][None])[0]
                has = np.all(np.isfinite(pix[j]), axis=1)
                centres[i, has] = pix[j, has]
        windows = self._windows(centres, pred, sigma)
        # --- detection in the windows -------------------------------------------------------
        obs = np.full((M, N, 2), np.nan)
        counts = np.zeros((M, N), int)
        masks = [[None] * N for _ in range(M)] if self.keep_masks else None
        col = self.colours_
        for v in range(N):
            wv = windows[:, v]
            live = (wv[:, 2] > wv[:, 0]) & (wv[:, 3] > wv[:, 1])
            if not live.any():
                continue
            # (Cr, Cb) of the box around this view's windows only, converted once
            bx0, by0 = wv[live, 0].min(), wv[live, 1].min()
            bx1, by1 = wv[live, 2].max(), wv[live, 3].max()
            crcb = to_crcb(images[v][by0:by1, bx0:bx1], self.normalise)
            f = self.calibration[v].focal
            zc = self.calibration[v].to_camera(pred)[:, 2]
            for i in np.nonzero(live)[0]:
                r_px = f * self.marker_radius / max(float(zc[i]), 0.05)
                big = int(self.max_area * np.pi * r_px ** 2) + 25
                d = detect_crcb(crcb, (bx0, by0), tuple(wv[i]), col.mean_[i, v],
                                col.icov_[i, v], self.threshold, self.min_pixels,
                                centres[i, v], r_px + 1.0, big,
                                self.disc * r_px + 1.0 if self.disc else 0.0, self.keep_masks)
                counts[i, v] = d.count
                obs[i, v] = d.xy
                if masks is not None:
                    masks[i][v] = d.mask
        # --- triangulation, gating, filtering -----------------------------------------------
        xn = self._normalise(obs)
        Xm, used, resid = triangulate_many(self.rig, xn, self.max_residual_px)
        flagged = np.zeros(M, bool)
        seen = np.all(np.isfinite(Xm), axis=1)
        score = np.where(seen & (self.lost | restart), np.inf, 0.0)
        if k > f0:
            check = np.nonzero(seen & ~self.lost & ~restart)[0]
            if len(check):
                d2 = self.kf.gate(check, Xm[check])
                score[check] = d2
                # a two-view point may be held to a closer agreement with the prediction
                lim = np.where(used[check].sum(axis=1) >= 3, self.gate_sigmas,
                               self.gate2_sigmas) ** 2
                bad = check[d2 > lim]
                seen[bad] = False
                Xm[bad], used[bad], resid[bad] = np.nan, False, np.nan
            # two markers cannot be in one place: a point on top of another marker's (its
            # measurement, else its prediction) is that marker seen by mistake, typically by a
            # lost marker whose grown windows found another of its colour; the point furthest
            # from its own prediction gives way
            score[restart & seen] = -1.0
            here = np.where(seen[:, None], Xm, np.where(self.lost[:, None], np.nan, pred))
            for i in sorted(np.nonzero(seen)[0], key=lambda i: -score[i]):
                d = np.linalg.norm(here - Xm[i], axis=1)
                d[i] = np.inf
                if np.any(d < 1.6 * self.marker_radius):
                    seen[i] = False
                    here[i] = np.nan if self.lost[i] else pred[i]
                    Xm[i], used[i], resid[i] = np.nan, False, np.nan
            if len(self.segments_):
                flagged = self._check_segments(seen, Xm, used, resid, xn, score, restart)
        # a lost marker comes back only when two frames in a row place it consistently (a
        # single consistent pair of views may be another marker of its colour passing by); a
        # user's correction is taken at once
        found = seen & self.lost & ~restart
        confirm = found & (np.linalg.norm(Xm - self.pending, axis=1) < self.confirm_m)
        self.pending = np.where(found[:, None] & ~confirm[:, None], Xm, np.nan)
        unconfirmed = found & ~confirm
        seen[unconfirmed] = False
        Xm[unconfirmed], used[unconfirmed], resid[unconfirmed] = np.nan, False, np.nan
        back = np.nonzero(seen & self.lost)[0]
        if len(back):
            self.kf.start(back, Xm[back])
        confident = seen & (used.sum(axis=1) >= 3) & ~self.lost & ~restart
        self.segments_.learn(Xm, confident)
        upd = np.nonzero(seen & ~self.lost)[0]
        # two views cannot show an error along their epipolar line: their point is trusted less
        r = np.where(used[upd].sum(axis=1) >= 3, 1.0, self.two_view_noise) * self.meas_std
        self.kf.update(upd, Xm[upd], r)
        self.lost[seen] = False
        self.gap[seen] = 0
        self.gap[~seen] += 1
        # a marker in a gap keeps moving as it was, but its velocity fades (time constant
        # gap_tau): a constant-velocity guess from the last few noisy frames is soon wrong, and
        # one carried for half a second at dance speeds would land a metre away
        self.kf.damp(~seen & ~self.lost, float(np.exp(-1.0 / (self.fps * self.gap_tau))))
        newly_lost = ~seen & ~self.lost & (self.gap > self.max_gap_frames)
        if newly_lost.any():
            # freeze a lost marker where it was last carried: its windows stay there and grow
            # with the covariance until two views find it again
            self.kf.freeze(newly_lost)
            self.lost |= newly_lost
        if self.segment_pull and len(self.segments_) and (~seen).any():
            # a marker not seen stays where its seen segment neighbours allow
            X = self.kf.position
            self.kf.x[:, :3] = self.segments_.pull(X, seen & np.all(np.isfinite(Xm), axis=1),
                                                   ~seen)
        state = np.where(seen, TRACKED, np.where(self.lost, LOST, PREDICTED)).astype(np.int8)
        xyz = self.kf.position
        xyz[state == LOST] = np.nan
        fr = FrameResult(k, xyz, state, used.sum(axis=1), resid, obs, counts, used, windows,
                         pred, Xm, flagged, masks)
        self._frames.append(FrameResult(k, xyz, state, fr.n_views, resid, obs, counts, used,
                                        windows, pred, Xm, flagged))
        return fr

    def _check_segments(self, seen: np.ndarray, Xm: np.ndarray, used: np.ndarray,
                        resid: np.ndarray, xn: np.ndarray, score: np.ndarray,
                        restart: np.ndarray) -> np.ndarray:
        """Set aside the placed markers that break their segments' lengths (in place).

        Parameters
        ----------
        seen : ndarray of bool, shape (M,), markers placed this frame (cleared where flagged)
        Xm : ndarray, shape (M, 3), m, their triangulated positions (NaN where flagged)
        used : ndarray of bool, shape (M, N), views kept (updated for a marker placed again)
        resid : ndarray, shape (M,), px, RMS reprojection residuals (updated likewise)
        xn : ndarray, shape (M, N, 2), the detections in normalised image coordinates
        score : ndarray, shape (M,), squared Mahalanobis distance of each point from its
            prediction (inf for a lost marker coming back, -1 at a user's correction)
        restart : ndarray of bool, shape (M,), markers restarted by a correction (never flagged)

        Returns
        -------
        flagged : ndarray of bool, shape (M,), markers placed by their views but set aside

        A blamed marker (:meth:`~livedance.capture.segments.SegmentCheck.blame`) is first
        triangulated again from subsets of its views (all but one; or pairs, with up to five
        views): a subset that places it within its gate and consistently with its segment
        neighbours is taken instead, with the most views and then the smallest residual.
        """
        flagged = self.segments_.blame(Xm, seen, score) & ~restart
        if not flagged.any():
            return flagged
        ok = seen & ~flagged
        for i in np.nonzero(flagged)[0]:
            alt = self._replace_views(i, xn[i], Xm, ok)
            if alt is not None:
                Xm[i], used[i], resid[i] = alt.X, alt.used, alt.residual_px
                flagged[i] = False
                ok[i] = True
        seen[flagged] = False
        Xm[flagged], used[flagged], resid[flagged] = np.nan, False, np.nan
        return flagged

    def _replace_views(self, i: int, x: np.ndarray, X: np.ndarray, ok: np.ndarray
                       ) -> Triangulated | None:
        """Marker ``i`` triangulated from a subset of its detections ``x`` (N, 2) normalised
        that keeps its segments with the ``ok`` markers at ``X`` (M, 3) m and its gate, or
        None."""
        have = np.nonzero(np.all(np.isfinite(x), axis=1))[0]
        subsets = list(combinations(have, len(have) - 1)) if len(have) >= 3 else []
        if 4 <= len(have) <= 5:
            subsets += list(combinations(have, 2))
        best, best_key = None, None
        others = [j for j in range(len(X)) if ok[j] and j != i]
        for sub in subsets:
            xs = np.full_like(x, np.nan)
            xs[list(sub)] = x[list(sub)]
            tr = triangulate(self.rig, xs, self.max_residual_px)
            if not np.all(np.isfinite(tr.X)):
                continue
            if not self.lost[i]:
                nv = int(tr.used.sum())
                lim = (self.gate_sigmas if nv >= 3 else self.gate2_sigmas) ** 2
                if self.kf.gate([i], tr.X[None])[0] > lim:
                    continue
            if others and np.min(np.linalg.norm(X[others] - tr.X, axis=1)) < (
                    1.6 * self.marker_radius):
                continue
            if not self.segments_.consistent(i, tr.X, X, ok):
                continue
            key = (int(tr.used.sum()), -tr.residual_px)
            if best_key is None or key > best_key:
                best, best_key = tr, key
        return best

    def finish(self) -> TrackResult:
        """End the take: the :class:`TrackResult` of every frame processed since :meth:`reset`
        (the same as :meth:`process` on all of them)."""
        res = _stack(self._frames, list(self.names_), self.fps, len(self.calibration))
        res.info = {"colour_mean": self.colours_.mean_.tolist() if self.colours_ else None}
        return res

    def process(self, frames: Iterable[list[np.ndarray]]) -> TrackResult:
        """Track a whole take: an iterable of per-frame lists of N images."""
        self.reset()
        for images in frames:
            self.process_online(images)
        return self.finish()


def reproject(calibration: Calibration, xyz: np.ndarray) -> np.ndarray:
    """Markers ``(M, 3)`` m -> pixels ``(M, N, 2)`` in every view (NaN where unknown)."""
    out = np.full((len(xyz), len(calibration), 2), np.nan)
    ok = np.all(np.isfinite(xyz), axis=1)
    for v, cam in enumerate(calibration):
        if ok.any():
            out[ok, v] = cam.project(xyz[ok])
    return out


__all__ = ["FrameResult", "LOST", "MarkerTracker", "PREDICTED", "STACKED", "STATE_NAMES",
           "TRACKED", "TrackResult", "reproject"]
