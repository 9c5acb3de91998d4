"""From a choreography (figures on the beat grid) to joint angles on the music's beats.

Figures are learned and generated on a **beat-normalised grid**: every take is resampled to
:data:`FRAMES_PER_BEAT` frames per beat (its beats are evenly spaced in the capture), with its
root made relative to where the take starts (position and heading).  A song's choreography is
laid on the same grid — figure ``f`` covers grid frames ``[FPB·b_f, FPB·(b_f + n_f))`` for its
beat span — and generated there, jointly for all figures, so transitions are smooth.  The grid
is then warped onto the music's real beat times (cubic interpolation at the output rate), which
puts every beat of every figure on a beat of the music whatever the tempo and its changes.

Generation (:class:`MotionGenerator`): ``method="mlpg"`` (default) solves maximum-likelihood
parameter generation (:func:`~livedance.motion.generate.mlpg`) with the figure's mean trajectory
as the static stream and its H^d state Gaussians over ``[Δ, Δ²]`` as the dynamic streams; near
figure boundaries the static stream is loosened so that the dynamics carry the transition.
``method="thesis"`` is §6.3.2: per-figure state sampling with oversampling, added to the mean
trajectory, then cubic boundary smoothing.  ``variation`` scales the random part (0 = the mean
performance); the generator is seeded.

Afterwards the feet are put on the floor and planted: the root height is offset so the lowest
foot point sits at :data:`FOOT_CLEARANCE`, and while a foot is in contact (low and slow) the root
is moved against that foot's horizontal slip, which removes skating by construction.  The dancer
is steered back toward the centre of the floor when a figure would take it beyond
``floor_radius`` (a gradual turn over that figure), so the root never drifts off.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from livedance.motion.generate import (
    dynamic_features,
    expected_durations,
    mlpg,
    resample_rows,
    smooth_boundaries,
    thesis_generate,
)

#: Grid frames per beat on which figures are modelled and generated.
FRAMES_PER_BEAT = 24
#: Height (m) of the lowest foot joint above the floor when the foot is flat.
FOOT_CLEARANCE = 0.03
#: Amplitude of the variation at ``variation=1``, as a fraction of each channel's spread.
VARIATION_SCALE = 0.15
#: Channels of the root's floor position (x, z), height and heading (yaw) in a pose frame.
ROOT_XZ, ROOT_Y, YAW = [0, 2], 1, 3


# --------------------------------------------------------------------------------------------
# training-side representation
# --------------------------------------------------------------------------------------------
def rot_y(theta: np.ndarray, xz: np.ndarray) -> np.ndarray:
    """Rotate horizontal vectors ``(..., 2)`` (x, z) by ``theta`` rad about +Y."""
    c, s = np.cos(theta), np.sin(theta)
    x, z = xz[..., 0], xz[..., 1]
    return np.stack([c * x + s * z, -s * x + c * z], axis=-1)


def relative_root(x: np.ndarray) -> np.ndarray:
    """Model frames ``(n, D)`` with the root made relative to frame 0 (position, heading)."""
    out = np.array(x, dtype=float, copy=True)
    yaw0 = out[0, YAW]
    out[:, [0, 2]] = rot_y(-yaw0, out[:, [0, 2]] - out[0, [0, 2]])
    out[:, YAW] -= yaw0
    return out


def figure_frames(angles: np.ndarray, n_beats: int, skeleton, source=None) -> np.ndarray:
    """A take's pose frames ``(n, n_dof)`` → beat-normalised model frames ``(n_beats·FPB, D)``.

    The take is retargeted to ``skeleton`` (from the performer's ``source`` skeleton), mapped
    to the model representation (:func:`livedance.motion.features.to_model`), made
    root-relative and resampled to :data:`FRAMES_PER_BEAT` frames per beat.
    """
    from livedance.motion.features import to_model

    a = np.asarray(angles, dtype=float)
    if source is not None:
        a = skeleton.retarget(a, source)
    x = relative_root(to_model(a, skeleton))
    return resample_rows(x, max(2, int(n_beats) * FRAMES_PER_BEAT))


def dance_features(frames: np.ndarray) -> np.ndarray:
    """H^d features of model frames ``(n, D)``: ``[Δ, Δ²]`` → ``(n, 2D)`` (thesis 3.4–3.6).

    Δ is (3.4); Δ² is the second difference ``f₊₁ − 2f + f₋₁`` of the MLPG windows
    (:data:`~livedance.motion.generate.DELTA_WINDOWS`) rather than (3.5)'s Δ of Δ, so the
    features H^d learns and the windows the generator inverts are the same.
    """
    D = frames.shape[1]
    return dynamic_features(frames)[:, D:]


# --------------------------------------------------------------------------------------------
# what the generator needs of a figure model
# --------------------------------------------------------------------------------------------
@dataclass
class FigureMotion:
    """Generation view of one figure's H^d model.

    ``transmat (P, P)``; ``means (P, 2D)`` and ``covars (P, 2D, 2D)`` over ``[Δ, Δ²]`` of the
    D model channels per grid frame; ``mean_traj (L, D)`` the figure's mean trajectory on the
    grid (``L = n_beats · FPB``).
    """

    label: str
    n_beats: int
    transmat: np.ndarray
    means: np.ndarray
    covars: np.ndarray
    mean_traj: np.ndarray

    @classmethod
    def from_hmm(cls, label: str, hmm, mean_traj: np.ndarray, n_beats: int) -> FigureMotion:
        """From a fitted :class:`livedance.learn.hmm.LeftToRightHMM` (single Gaussian)."""
        means = np.asarray(hmm.means_)[:, 0]
        cov = np.asarray(hmm.covars_)[:, 0]
        if cov.ndim == 2:  # diagonal
            cov = np.einsum("pi,ij->pij", cov, np.eye(cov.shape[1]))
        return cls(label, int(n_beats), np.asarray(hmm.transmat_), means, cov,
                   np.asarray(mean_traj, dtype=float))

    @classmethod
    def from_projected_hmm(cls, label: str, hmm, mean_traj: np.ndarray, components: np.ndarray,
                           scale: np.ndarray, offset: np.ndarray) -> FigureMotion:
        """From an HMM fitted on projected features ``z = ((f − offset) / scale) @ componentsᵀ``.

        Means map back exactly; covariances as ``scale² · diag(Cᵀ Σ C)`` (the diagonal is all
        MLPG uses), plus 1 % of each feature's scale² for the variance the projection dropped.
        """
        C = np.asarray(components, dtype=float)  # (k, F)
        sd = np.asarray(scale, dtype=float)
        mz = np.asarray(hmm.means_)[:, 0]  # (P, k)
        Sz = np.asarray(hmm.covars_)[:, 0]  # (P, k, k)
        means = (mz @ C) * sd + np.asarray(offset, dtype=float)
        var = np.einsum("ki,pkl,li->pi", C, Sz, C) * sd**2 + 0.01 * sd**2
        cov = np.einsum("pi,ij->pij", var, np.eye(len(sd)))
        n_beats = max(1, int(round(len(mean_traj) / FRAMES_PER_BEAT)))
        return cls(label, n_beats, np.asarray(hmm.transmat_), means, cov,
                   np.asarray(mean_traj, dtype=float))

    @property
    def n_channels(self) -> int:
        return self.mean_traj.shape[1]


def motions_from_dance_models(dance) -> dict[str, FigureMotion]:
    """``label → FigureMotion`` of a fitted :class:`livedance.learn.dance.DanceFigureModels`
    trained on projected grid features (see :func:`FigureMotion.from_projected_hmm`)."""
    return {lab: FigureMotion.from_projected_hmm(lab, m, mt, dance.components_,
                                                 dance.feature_scale_, dance.feature_mean_)
            for lab, m, mt in zip(dance.labels_, dance.models_, dance.mean_traj_)}


@dataclass
class Motion:
    """Generated motion: ``angles (T, n_dof)`` Euler pose frames at ``fps`` starting at ``t0`` s.

    ``labels (T,)`` the figure at each frame, ``beat (T,)`` the fractional beat index (from the
    song's first beat), ``boundaries`` interior figure boundary times (s).
    """

    angles: np.ndarray
    fps: float
    t0: float
    labels: np.ndarray
    beat: np.ndarray
    boundaries: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def times(self) -> np.ndarray:
        return self.t0 + np.arange(len(self.angles)) / self.fps


# --------------------------------------------------------------------------------------------
# generation
# --------------------------------------------------------------------------------------------
@dataclass
class Span:
    label: str
    g0: int  # first grid frame
    n: int  # grid frames
    model: FigureMotion | None


class MotionGenerator:
    """Generate joint angles for a choreography, on the beat.

    Parameters
    ----------
    skeleton: the canonical :class:`~livedance.motion.skeleton.Skeleton` to animate.
    models: ``label → FigureMotion``.
    fps: output frame rate (Hz).
    method: ``"mlpg"`` (default) or ``"thesis"``.
    variation: scale of the random variation (0 = the mean performance).
    static_std: (m, rad) standard deviation of the mean-trajectory (static) stream inside
        figures; loosened ×``boundary_loosen`` within half a beat of each boundary.  Tight by
        default (``bench/motion.py``: looser targets smooth the steps away and lower the BAS).
    floor_radius: metres from the centre beyond which the dancer is steered back.
    foot_lock: plant the feet (root correction against foot slip) and keep them on the floor.
    seed: random seed.
    """

    def __init__(self, skeleton, models: dict[str, FigureMotion], fps: float = 60.0,
                 method: str = "mlpg", variation: float = 1.0,
                 static_std: tuple[float, float] = (0.002, 0.004), boundary_loosen: float = 20.0,
                 floor_radius: float = 1.5, foot_lock: bool = True, seed: int | None = 0):
        if method not in ("mlpg", "thesis"):
            raise ValueError(f"method must be 'mlpg' or 'thesis', got {method!r}")
        if variation < 0:
            raise ValueError("variation must be >= 0")
        self.skeleton, self.models, self.fps = skeleton, models, float(fps)
        self.method, self.variation = method, float(variation)
        self.static_std, self.boundary_loosen = static_std, boundary_loosen
        self.floor_radius, self.foot_lock, self.seed = floor_radius, foot_lock, seed

    # --- grid layout --------------------------------------------------------------------
    def _spans(self, figures) -> list[Span]:
        spans, g = [], None
        for label, start_beat, n_beats in figures:
            g0 = int(start_beat) * FRAMES_PER_BEAT
            if g is not None and g0 != g:
                raise ValueError("figures must be contiguous (each starts where the previous "
                                 "ends)")
            n = int(n_beats) * FRAMES_PER_BEAT
            if n <= 0:
                raise ValueError(f"figure {label} has no beats")
            spans.append(Span(label, g0, n, self.models.get(label)))
            g = g0 + n
        if not spans:
            raise ValueError("empty choreography")
        return spans

    # --- composition of figure-relative roots into one floor path ------------------------
    def _compose(self, spans: list[Span], rng) -> list[np.ndarray]:
        """Each span's mean trajectory (resampled to its length) in floor coordinates."""
        state = self.floor_state()
        return [self.compose_one(sp, state) for sp in spans]

    def floor_state(self) -> dict:
        """Where the dancer is on the floor between figures (updated by :meth:`compose_one`)."""
        return {"pos": np.zeros(2), "yaw": 0.0, "last": None, "rest": None}

    def compose_one(self, sp: Span, state: dict) -> np.ndarray:
        """One span's mean trajectory in floor coordinates, continuing from ``state``."""
        D = self.skeleton.n_dof
        pos, yaw = state["pos"], state["yaw"]
        if sp.model is None:  # HOLD or a figure without motion: stand still
            if state["last"] is None:
                rest = np.zeros(D) if state["rest"] is None else state["rest"]
                rest[ROOT_Y] = self.skeleton.hip_height() + FOOT_CLEARANCE
                state["rest"] = state["last"] = rest
            return np.repeat(state["last"][None], sp.n, axis=0)
        m = resample_rows(sp.model.mean_traj, sp.n)
        d_end = m[-1, [0, 2]]
        turn = 0.0
        if self.floor_radius and np.hypot(*pos) > self.floor_radius and np.hypot(*d_end) > 0.1:
            # gradual turn over this figure so that its net travel points to the centre
            want = np.arctan2(-pos[0], -pos[1])  # heading of the direction to the centre
            have = np.arctan2(*rot_y(yaw, d_end))
            turn = float(np.clip(np.angle(np.exp(1j * (want - have))), -np.pi / 2,
                                 np.pi / 2))
        ramp = yaw + turn * np.linspace(0.0, 1.0, sp.n)
        step = np.diff(m[:, [0, 2]], axis=0, prepend=m[:1, [0, 2]])
        g = m.copy()
        g[:, [0, 2]] = pos + np.cumsum(rot_y(ramp, step), axis=0)
        g[:, YAW] = m[:, YAW] + ramp
        state["pos"], state["yaw"] = g[-1, [0, 2]], float(g[-1, YAW])
        state["last"] = g[-1].copy()
        return g

    # --- the two generators on the grid -------------------------------------------------
    def span_targets(self, sp: Span, comp: np.ndarray, has_prev: bool, has_next: bool
                      ) -> tuple[np.ndarray, np.ndarray]:
        """MLPG targets of one span: ``means, var (n, 3, D)`` (statics, Δ, Δ²); the static
        target is loosened near a boundary with a neighbour (``has_prev``/``has_next``)."""
        D = self.skeleton.n_dof
        means = np.zeros((sp.n, 3, D))
        var = np.full((sp.n, 3, D), np.inf)
        s_lin, s_rot = self.static_std
        sstd = np.full(D, s_rot)
        sstd[:3] = s_lin
        half = FRAMES_PER_BEAT // 2
        means[:, 0] = comp
        loosen = np.ones(sp.n)
        k = np.arange(sp.n)
        edge = np.minimum(k, sp.n - 1 - k)
        ramp = np.clip(1.0 - edge / max(half, 1), 0.0, 1.0)
        if has_prev:
            loosen += (self.boundary_loosen - 1.0) * ramp * (k < sp.n / 2)
        if has_next:
            loosen += (self.boundary_loosen - 1.0) * ramp * (k >= sp.n / 2)
        var[:, 0] = (sstd[None] * loosen[:, None]) ** 2
        if sp.model is None:
            var[:, 1:] = 1e-6  # still: velocity and acceleration zero
            means[:, 1:] = 0.0
            var[:, 0] = (sstd[None] * 0.2) ** 2
        else:
            mdl = sp.model
            states = np.repeat(np.arange(len(mdl.transmat)),
                               expected_durations(mdl.transmat, sp.n))
            mu = mdl.means[states]  # (n, 2D) in the figure's own root frame
            v = np.einsum("pii->pi", mdl.covars)[states]
            mu, v = self._rotate_dynamics(mu, v, comp[:, YAW] - mdl_yaw(sp, comp))
            means[:, 1], means[:, 2] = mu[:, :D], mu[:, D:]
            var[:, 1], var[:, 2] = v[:, :D], v[:, D:]
        var[:, 1:] = np.maximum(var[:, 1:], 1e-10)
        return means, var

    def _grid_mlpg(self, spans, composed, rng) -> np.ndarray:
        last = len(spans) - 1
        parts = [self.span_targets(sp, comp, k > 0, k < last)
                 for k, (sp, comp) in enumerate(zip(spans, composed))]
        means = np.concatenate([p[0] for p in parts])
        var = np.concatenate([p[1] for p in parts])
        if self.variation > 0:
            means[:, 0] += self._smooth_deviation(spans, composed, rng)
        return mlpg(means, var)

    def _smooth_deviation(self, spans, composed, rng) -> np.ndarray:
        """Seeded, smooth random deviation of the static target ``(G, D)``.

        Per figure and channel: Gaussian noise low-passed with a one-beat correlation time,
        scaled to ``variation × VARIATION_SCALE ×`` the channel's spread within the figure
        (channels that do not move in a figure do not vary), tapered to zero at the figure's
        ends so figures still join.
        """
        return np.concatenate([self.span_deviation(sp, comp, rng)
                               for sp, comp in zip(spans, composed)])

    def span_deviation(self, sp: Span, comp: np.ndarray, rng) -> np.ndarray:
        """:meth:`_smooth_deviation` of one span (draws from ``rng`` only for a moving one)."""
        if sp.model is None:
            return np.zeros_like(comp)
        z = gaussian_filter1d(rng.standard_normal(comp.shape), FRAMES_PER_BEAT / 2.0,
                              axis=0, mode="reflect")
        z /= np.maximum(z.std(axis=0, keepdims=True), 1e-9)
        spread = comp.std(axis=0)
        taper = np.sin(np.pi * (np.arange(sp.n) + 0.5) / sp.n)[:, None]
        return self.variation * VARIATION_SCALE * spread * z * taper

    def _rotate_dynamics(self, mu, v, yaw):
        """Rotate the root's horizontal Δ/Δ² statistics from figure to floor coordinates."""
        D = self.skeleton.n_dof
        mu = mu.copy()
        v = v.copy()
        for off in (0, D):
            mu[:, [off, off + 2]] = rot_y(yaw, mu[:, [off, off + 2]])
            iso = 0.5 * (v[:, off] + v[:, off + 2])  # isotropic: rotation-invariant
            v[:, off] = v[:, off + 2] = iso
        return mu, v

    def _grid_thesis(self, spans, composed, rng) -> np.ndarray:
        parts = []
        bounds = []
        g = 0
        for sp, comp in zip(spans, composed):
            if sp.model is None:
                parts.append(comp)
            else:
                mdl = sp.model
                yaw = comp[:, YAW] - mdl_yaw(sp, comp)
                mu, cov = mdl.means, mdl.covars
                x = thesis_generate(mu, cov, mdl.transmat, sp.n, mdl.mean_traj,
                                    oversample=4, variation=self.variation, rng=rng)
                # compose the generated (figure-relative) root like the mean trajectory
                dev = x - resample_rows(mdl.mean_traj, sp.n)
                dev[:, [0, 2]] = rot_y(yaw, dev[:, [0, 2]])
                parts.append(comp + dev)
            g += sp.n
            bounds.append(g)
        return smooth_boundaries(np.concatenate(parts), bounds[:-1], FRAMES_PER_BEAT // 4)

    # --- public -------------------------------------------------------------------------
    def generate(self, figures, beats: np.ndarray, t_start: float | None = None,
                 t_end: float | None = None) -> Motion:
        """Joint angles for ``figures`` = ``[(label, start_beat, n_beats), ...]``.

        ``beats``: the song's beat times (s), ``start_beat`` indexes them.  Output frames cover
        ``[t_start, t_end)`` (default: the choreography's span) at ``fps``.
        """
        from livedance.data.corpus import beat_time
        from livedance.motion.features import from_model

        beats = np.asarray(beats, dtype=float)
        if len(beats) < 2:
            raise ValueError("need at least two beats")
        spans = self._spans(figures)
        rng = np.random.default_rng(self.seed)
        composed = self._compose(spans, rng)
        grid = (self._grid_mlpg if self.method == "mlpg" else self._grid_thesis)(
            spans, composed, rng)
        # warp the grid onto the music's beat times
        g_first = spans[0].g0
        G = len(grid)
        b0 = g_first / FRAMES_PER_BEAT
        b1 = b0 + G / FRAMES_PER_BEAT
        t_a = beat_time(beats, b0) if t_start is None else float(t_start)
        t_b = beat_time(beats, b1) if t_end is None else float(t_end)
        n_out = max(1, int(np.floor((t_b - t_a) * self.fps + 1e-9)))
        t = t_a + np.arange(n_out) / self.fps
        bidx = time_to_beat(beats, t)
        gpos = np.clip((bidx - b0) * FRAMES_PER_BEAT, 0, G - 1)
        x = CubicSpline(np.arange(G), grid, axis=0)(gpos)
        angles = from_model(x, self.skeleton)
        if self.foot_lock:
            angles = self._feet(angles)
        starts = np.array([sp.g0 for sp in spans]) / FRAMES_PER_BEAT
        which = np.clip(np.searchsorted(starts, bidx, side="right") - 1, 0, len(spans) - 1)
        labels = np.array([sp.label for sp in spans])[which]
        inner = [beat_time(beats, s) for s in starts[1:]]
        return Motion(angles, self.fps, t_a, labels, bidx, np.array(inner),
                      {"method": self.method, "variation": self.variation, "seed": self.seed})

    def _feet(self, angles: np.ndarray) -> np.ndarray:
        a = plant_feet(self.skeleton, angles, self.fps)
        if self.floor_radius:
            a[:, [0, 2]] = keep_on_floor(a[:, [0, 2]], self.fps, 2.0 * self.floor_radius)
        return a


def mdl_yaw(sp: Span, comp: np.ndarray) -> np.ndarray:
    """Yaw of the figure's own (relative) mean trajectory, resampled to the span."""
    return resample_rows(sp.model.mean_traj[:, [YAW]], sp.n)[:, 0]


def time_to_beat(beats: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Fractional beat index of times ``t`` (linear between beats, extrapolated at the ends)."""
    idx = np.interp(t, beats, np.arange(len(beats), dtype=float))
    p0 = beats[1] - beats[0]
    p1 = beats[-1] - beats[-2]
    idx = np.where(t < beats[0], (t - beats[0]) / p0, idx)
    return np.where(t > beats[-1], len(beats) - 1 + (t - beats[-1]) / p1, idx)


def keep_on_floor(xz: np.ndarray, fps: float, radius: float, tau: float = 4.0) -> np.ndarray:
    """Pull a root path ``(T, 2)`` back inside ``radius`` m of the centre, slowly.

    Foot planting moves the root after the figures were steered, so long songs can wander.
    Where the path leaves the disc, the overshoot is removed by a displacement low-passed over
    ``tau`` s (Gaussian), i.e. a drift of a few cm/s — below what reads as skating — instead of
    a wall.  Paths inside the disc are returned unchanged.
    """
    r = np.hypot(xz[:, 0], xz[:, 1])
    if len(xz) < 3 or r.max() <= radius:
        return xz
    over = np.where(r > radius, 1.0 - radius / np.maximum(r, 1e-9), 0.0)[:, None] * xz
    pull = gaussian_filter1d(over, tau * fps / 2.0, axis=0, mode="nearest")
    out = xz - pull
    for _ in range(3):  # the low-pass shaves the peaks: repeat on what is still outside
        r = np.hypot(out[:, 0], out[:, 1])
        if r.max() <= radius * 1.05:
            break
        over = np.where(r > radius, 1.0 - radius / np.maximum(r, 1e-9), 0.0)[:, None] * out
        out = out - gaussian_filter1d(over, tau * fps / 2.0, axis=0, mode="nearest")
    return out


def foot_joints(skeleton) -> dict[str, list[int]]:
    """Ankle and toe joint indices per side."""
    names = skeleton.names
    return {side: [names.index(f"{side}Foot"), names.index(f"{side}Toe")]
            for side in ("Left", "Right")}


def plant_feet(skeleton, angles: np.ndarray, fps: float, contact_margin: float = 0.06,
               contact_speed: float = 2.5, smooth: float = 1.0) -> np.ndarray:
    """Put the feet on the floor and stop the support foot from sliding, by moving the root.

    ``angles (T, n_dof)`` → corrected copy.  Height: the root is offset so that the lowest
    foot joint's 5th-percentile height is :data:`FOOT_CLEARANCE` (and never sinks below half
    of it).  Slip: in every frame the support foot is the lower of the two (ties broken by the
    slower); while it is within ``contact_margin`` of the clearance height and slower than
    ``contact_speed`` m/s it is planted: the root's horizontal velocity is corrected by minus
    the velocity of that foot's lowest joint (so a pivot on the ball of the foot stays put),
    lightly smoothed (``smooth`` frames) so the correction does not jerk.
    The free foot keeps its motion (a ballroom foot brushes the floor while it steps).
    """
    a = np.array(angles, dtype=float, copy=True)
    pos = skeleton.fk(a)
    feet = foot_joints(skeleton)
    low = np.stack([pos[:, j, 1].min(axis=1) for j in feet.values()], axis=1)  # (T, 2)
    lowest = low.min(axis=1)
    lift = FOOT_CLEARANCE - np.percentile(lowest, 5)
    lift_t = np.maximum(lift, FOOT_CLEARANCE * 0.5 - lowest)
    lift_t = gaussian_filter1d(lift_t, 3.0) if len(lift_t) > 6 else lift_t
    lift_t = np.maximum(lift_t, lift)
    a[:, 1] += lift_t
    low = low + lift_t[:, None]
    # each foot's floor point: its lowest joint (the ball of the foot on a pivot, the heel…)
    t = np.arange(len(a))
    jvel = [np.gradient(pos[:, j][:, :, [0, 2]], axis=0) for j in feet.values()]  # (T, k, 2)
    lowest_j = [np.argmin(pos[:, j, 1], axis=1) for j in feet.values()]
    vel = np.stack([v[t, k] for v, k in zip(jvel, lowest_j)], axis=1)  # (T, 2, 2) m/frame
    speed = np.linalg.norm(vel, axis=2) * fps
    support = np.argmin(low + 0.01 * speed, axis=1)  # (T,)
    s_low, s_speed = low[t, support], speed[t, support]
    planted = (s_low < FOOT_CLEARANCE + contact_margin) & (s_speed < contact_speed)
    corr = -vel[t, support] * planted[:, None]  # (T, 2)
    if smooth > 0 and len(corr) > 6:
        corr = gaussian_filter1d(corr, smooth, axis=0)
    a[:, [0, 2]] += np.cumsum(corr, axis=0)
    return a
