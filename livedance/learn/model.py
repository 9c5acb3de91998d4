"""The trained livedance model: style classifier + H^m + C + X (+ H^d), training and synthesis.

:func:`prepare_songs` turns :class:`~livedance.data.corpus.Performance` objects into the
arrays the models learn from (cached CSCC/MFCC), :func:`train_model` fits every model, and
:meth:`DanceModel.choreograph` makes a figure sequence for a new song.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from livedance.data.corpus import HOLD, Performance, beat_time, display_label, label_key
from livedance.learn.choreo import ChoreographyModel
from livedance.learn.dance import DanceFigureModels
from livedance.learn.decode import SCENARIOS, Segment, beat_frames, build_lattice
from livedance.learn.exchange import ExchangeableFigures
from livedance.learn.features import model_fps, pool_frames, standardise
from livedance.learn.measure import MeasureModels
from livedance.learn.style import StyleClassifier
from livedance.pool import imap as pool_imap

#: Default hyper-parameters (saved in every model file).
DEFAULT_CONFIG = {
    "pool": 5,  # CSCC frames averaged per model frame: 99.77 fps → 19.955 fps (model_fps)
    "acoustic_weight": 0.05,  # ≈ 1/20 fps: acoustic log-likelihoods in nats per second
    "position_share": 0.05,  # in-bar positions where ≥ 5 % of training figures start are nodes
    "min_beats": 2,
    "max_beats": 16,
    "hm_n_mix": 2,
    "hm_states_per_beat": 0.5,
    "hm_max_states": 6,
    "hm_n_iter": 6,
    "style_n_mix": 4,
    "style_n_states": 3,
    "style_rhythm_weight": 1.0,  # 0 = the thesis' MFCC-only classifier
    "x_n_frames": 12,
    "x_max_clusters": 8,
    "x_min_count": 1,
    "x_min_lift": 1.5,
    "bigram_alpha": 0.5,
    "ngram_order": 2,  # 3: best path by token passing on the interpolated trigram
    "hd_pool": 4,  # motion frames averaged per H^d frame: 80 Hz capture → 20 Hz
    "hd_min_covar": 0.05,  # on z-scored, PCA-projected motion features
    "hd_components": 12,  # principal components of the motion features H^d models
}


def dance_training_data(takes: dict, skeleton, subjects: dict | None = None
                        ) -> tuple[dict[str, list[np.ndarray]], dict[str, list[np.ndarray]], float]:
    """H^d training arrays from figure takes (``label → [FigureTake]``, angles ``(n, n_dof)``).

    Every take is put on the beat-normalised grid of :mod:`livedance.motion.synthesize`
    (retargeted to ``skeleton`` from its performer's skeleton in ``subjects``, model pose
    representation, root relative to the take's start, ``FRAMES_PER_BEAT`` frames per beat).
    Features (§6.1.3, eqs. 3.4–3.6): ``[Δf, Δ²f]`` of those frames; trajectories: the frames
    themselves (for the mean trajectory).  Returns ``(features, trajectories, frames_per_beat)``.
    """
    from livedance.motion.synthesize import FRAMES_PER_BEAT, dance_features, figure_frames

    feats: dict[str, list[np.ndarray]] = {}
    trajs: dict[str, list[np.ndarray]] = {}
    subjects = subjects or {}
    for label, tks in takes.items():
        for tk in tks:
            a = np.asarray(tk.angles, dtype=np.float64)
            if len(a) < 8 or not tk.n_beats:
                continue
            x = figure_frames(a, tk.n_beats, skeleton, subjects.get(tk.subject))
            feats.setdefault(label, []).append(dance_features(x))
            trajs.setdefault(label, []).append(x)
    return feats, trajs, float(FRAMES_PER_BEAT)


@dataclass
class SongData:
    """A performance with its model-ready features.

    ``X (T, 36)``: CSCC pooled to ``fps`` (:func:`~livedance.learn.features.model_fps`) and
    standardised per song; ``mfcc (n, 39)`` at 99.77 fps
    (:data:`~livedance.learn.features.FEATURE_FPS`).
    """

    perf: Performance
    X: np.ndarray
    mfcc: np.ndarray
    fps: float


def song_labels(perf: Performance) -> list[tuple[str, int, int]]:
    """``(label key, start_beat, n_beats)`` of a performance's figures."""
    return [(label_key(f.label, perf.style), f.start_beat, f.n_beats) for f in perf.figures]


def song_matrix(cscc: np.ndarray, pool: int) -> np.ndarray:
    """Model frames of a song's CSCC ``(n, 36)`` at 99.77 fps: pooled, then z-scored per song."""
    return standardise(pool_frames(cscc, pool))


def prepare_songs(performances: list[Performance], pool: int = DEFAULT_CONFIG["pool"],
                  n_jobs: int = 2, progress=None) -> list[SongData]:
    """Features of every performance with audio (cached, ``n_jobs`` processes); performances
    without figures (music of a known style only) are kept: they train the style classifier."""
    from livedance.learn.features import many_song_features

    perfs = [p for p in performances if p.audio is not None]
    feats = many_song_features([p.audio for p in perfs], n_jobs=n_jobs, progress=progress)
    return [SongData(p, song_matrix(f["cscc"], pool), f["mfcc"], model_fps(pool))
            for p, f in zip(perfs, feats, strict=False)]


def figure_frames(song: SongData, start_beat: int, end_beat: int) -> tuple[int, int]:
    f = beat_frames(song.perf.beats, np.array([start_beat, end_beat]), song.fps)
    return int(np.clip(f[0], 0, len(song.X))), int(np.clip(f[1], 0, len(song.X)))


def beat_labels(figures, n: int) -> np.ndarray:
    """Label of the figure covering each beat ``0..n-1`` (``""`` where none).

    ``figures``: ``(label, start_beat, n_beats)`` tuples or objects with those attributes.
    """
    out = np.full(n, "", dtype=object)
    for f in figures:
        lab, a, nb = f if isinstance(f, tuple) else (f.label, f.start_beat, f.n_beats)
        out[max(0, a):min(n, a + nb)] = lab
    return out


def bar_spans(perf: Performance, start: int, end: int) -> list[tuple[int, int]]:
    """``(downbeat, next downbeat)`` beat-index pairs of the bars starting in ``[start, end)``."""
    db = np.flatnonzero(np.asarray(perf.beat_in_bar) == 1)
    db = db[(db >= start) & (db < end)]
    nxt = np.append(db[1:], end)
    return [(int(a), int(min(b, end))) for a, b in zip(db, nxt, strict=False) if b > a]


@dataclass
class DanceModel:
    """Everything :func:`train_model` learns; see the module docstring of each part."""

    config: dict
    style: StyleClassifier
    measure: MeasureModels
    choreo: ChoreographyModel
    exchange: ExchangeableFigures
    meters: dict[str, int]
    positions: dict[int, list[int]]
    dance: DanceFigureModels | None = None
    info: dict = field(default_factory=dict)

    @property
    def fps(self) -> float:
        """Measure frames per second (19.955 for ``pool`` 5): the music at song time ``t`` s is
        measure frame ``t * fps`` (:func:`~livedance.learn.features.model_fps`)."""
        return model_fps(self.config["pool"])

    def style_labels(self, style: str) -> list[str]:
        return [lab for lab in self.choreo.style_labels(style) if lab in self.measure.labels_]

    def groups(self, labels: list[str]) -> np.ndarray:
        """``(N, N)`` bool exchangeable indicator restricted to ``labels``."""
        return np.array([[self.exchange.exchangeable(a, b) for b in labels] for a in labels])

    def motions(self) -> dict:
        """``label key → FigureMotion`` for :class:`livedance.motion.synthesize.MotionGenerator`
        (H^d mapped back from its principal components); empty without motion models."""
        from livedance.motion.synthesize import motions_from_dance_models

        return motions_from_dance_models(self.dance) if self.dance is not None else {}

    def motion_sources(self) -> dict[str, dict]:
        """``label key → source record`` of every motion model: ``{"kind": "captured",
        "takes": [...], "text"}`` or a derived one (``"from"``, ``"takes"``, ``"n_beats"``,
        ``"beats_per_bar"``, ``"first_foot"``, ... see :mod:`livedance.learn.derive`).
        A model file from before sources were recorded gives ``{"kind": "captured"}`` records
        without takes."""
        if self.dance is None:
            return {}
        known = getattr(self.dance, "sources_", None) or {}
        return {lab: dict(known.get(lab) or {"kind": "captured", "takes": [],
                                             "text": "captured (takes not recorded in this "
                                                     "model file)"})
                for lab in self.dance.labels_}

    def motion_source(self, label: str) -> str:
        """Where figure ``label``'s motion came from, one line: ``"captured: C-3-1, C-3-2"``,
        ``"derived from R-1 takes R-1-1, R-1-2: 3 steps put on the beats of one 3-beat bar
        (from 4 beats per bar), left foot first"``, or ``"none: …"`` for HOLD and figures
        without motion (the dancer stands).  ``label``: a model key (``"W-5"``, ``"W-HOLD"``)
        or a display label (``"HOLD"``)."""
        if label == HOLD or label.endswith(f"-{HOLD}"):
            return "none: HOLD (the dancer stands still)"
        src = self.motion_sources().get(label)
        if src is None:
            return "none: no motion for this figure (the dancer stands still)"
        return str(src.get("text") or src.get("kind"))

    def motion_kind(self, label: str) -> str:
        """``"captured"``, ``"derived"`` or ``"none"`` (see :meth:`motion_source`)."""
        if label == HOLD or label.endswith(f"-{HOLD}"):
            return "none"
        src = self.motion_sources().get(label)
        return "none" if src is None else str(src.get("kind", "captured"))

    def skeleton(self):
        """The skeleton the motion was learned on (stored at training), else the canonical."""
        from livedance.motion.skeleton import Skeleton, canonical_skeleton

        d = self.info.get("skeleton") if isinstance(self.info, dict) else None
        return Skeleton.from_dict(d) if d else canonical_skeleton()

    def classify(self, mfcc: np.ndarray, beats: np.ndarray | None = None,
                 beat_in_bar: np.ndarray | None = None, rhythm_weight: float | None = None,
                 rhythm: tuple[int, float] | None = None, octave_error: float | None = None
                 ) -> tuple[str, float]:
        """Style code and confidence of MFCC frames (and their beats, or a ``(meter, BPM)``
        ``rhythm``, for the rhythm term; ``rhythm_weight`` and ``octave_error`` override the
        model's: :meth:`~livedance.learn.style.StyleClassifier.predict`)."""
        st, conf, _ = self.style.predict(mfcc, beats, beat_in_bar, rhythm_weight, rhythm,
                                         octave_error)
        return st, conf

    def lattice(self, X: np.ndarray, beats: np.ndarray, beat_in_bar: np.ndarray, style: str,
                start: int = 0, end: int | None = None, segments: np.ndarray | None = None):
        """Decoding lattice of a song (``segments``: given boundary beats, see
        :func:`~livedance.learn.decode.build_lattice`)."""
        labels = self.style_labels(style)
        meter = self.meters.get(style) or (int(np.max(beat_in_bar)) if len(beat_in_bar) else 4)
        offsets = set(self.positions.get(meter, [0]))
        end = len(beats) if end is None else end
        return build_lattice(X, self.fps, beats, meter, start, end, offsets, labels,
                             self.measure, self.choreo, self.config["acoustic_weight"], segments)

    def choreograph(self, X: np.ndarray, beats: np.ndarray, beat_in_bar: np.ndarray, style: str,
                    scenario: str = "best", seed: int = 0, start: int | None = None,
                    end: int | None = None, lattice=None) -> list[Segment]:
        """Figure sequence for song frames ``X`` (see :func:`song_matrix`) on its beats.

        Figures start on the first downbeat (or ``start``) and tile the beats up to ``end``.
        """
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}")
        if start is None:
            db = np.flatnonzero(np.asarray(beat_in_bar) == 1)
            start = int(db[0]) if len(db) else 0
        lat = lattice or self.lattice(X, beats, beat_in_bar, style, start, end)
        rng = np.random.default_rng(seed)
        groups = self.groups(lat.labels) if scenario == "exchangeable" else None
        return lat.decode(scenario, rng, groups)


def exchange_pieces(songs: list[SongData]) -> list[tuple[list[np.ndarray], list[str]]]:
    """Per piece: static chroma ``(n, 12)`` of every measure of its choreography, and the figure
    on each measure's first beat (measures = ``meter`` beats from the first figure)."""
    pieces = []
    for s in songs:
        p = s.perf
        ref = song_labels(p)
        start, end = ref[0][1], ref[-1][1] + ref[-1][2]
        meter = int(np.max(p.beat_in_bar)) if len(p.beat_in_bar) else p.meter
        lab = beat_labels(ref, end + 1)
        mats, labs = [], []
        for a in range(start, end, meter):
            fa, fb = figure_frames(s, a, min(a + meter, end))
            if fb - fa >= 2 and lab[a]:
                mats.append(s.X[fa:fb, :12])
                labs.append(lab[a])
        pieces.append((mats, labs))
    return pieces


def learn_positions(perfs: list[Performance], share: float) -> dict[int, list[int]]:
    """Beat offsets within the bar, counted from the first figure's start, where at least
    ``share`` of the training figures start, per meter (0 = on the choreography's bar line).

    Offsets are relative to the first figure rather than to the tracked downbeats because the
    tracker's bar phase and the choreographer's disagree on some pieces.
    """
    counts: dict[int, Counter] = {}
    for p in perfs:
        meter = int(np.max(p.beat_in_bar)) if len(p.beat_in_bar) else p.meter
        c = counts.setdefault(meter, Counter())
        first = p.figures[0].start_beat
        for f in p.figures:
            c[int((f.start_beat - first) % meter)] += 1
    out = {}
    for meter, c in counts.items():
        tot = sum(c.values())
        out[meter] = sorted({0} | {pos for pos, n in c.items() if n >= share * tot})
    return out


def _fit_style(songs: list[SongData], cfg: dict) -> StyleClassifier:
    perfs = [s.perf for s in songs]
    return StyleClassifier(n_states=cfg["style_n_states"], n_mix=cfg["style_n_mix"], pool=4,
                           rhythm_weight=cfg["style_rhythm_weight"]).fit(
        [s.mfcc for s in songs], [p.style for p in perfs],
        [(p.beats, p.beat_in_bar) for p in perfs])


def _fit_measure(songs: list[SongData], cfg: dict) -> MeasureModels:
    examples: dict[str, list[np.ndarray]] = {}
    nbeats: dict[str, list[int]] = {}
    for s in songs:
        for lab, b0, nb in song_labels(s.perf):
            a, b = figure_frames(s, b0, b0 + nb)
            if b - a >= 2:
                examples.setdefault(lab, []).append(s.X[a:b])
                nbeats.setdefault(lab, []).append(nb)
    return MeasureModels(states_per_beat=cfg["hm_states_per_beat"],
                         max_states=cfg["hm_max_states"], n_mix=cfg["hm_n_mix"],
                         n_iter=cfg["hm_n_iter"]).fit(examples, nbeats)


def _fit_exchange(songs: list[SongData], cfg: dict) -> ExchangeableFigures:
    return ExchangeableFigures(n_frames=cfg["x_n_frames"], max_clusters=cfg["x_max_clusters"],
                               min_count=cfg["x_min_count"],
                               min_lift=cfg["x_min_lift"]).fit(exchange_pieces(songs))


def fit_dance(features: dict, trajectories: dict | None, cfg: dict,
              sources: dict | None = None) -> DanceFigureModels:
    """H^d on ``features`` (``label → [(n, F) arrays]``); ``sources`` (``label → source
    record``, :mod:`livedance.learn.derive`) is kept as ``sources_``.  The z-scoring and the
    principal components come from the captured figures only (all figures when none is marked
    derived), so deriving figures leaves the captured figures' models as they were."""
    sources = sources or {}
    basis = [f for k, v in features.items() if sources.get(k, {}).get("kind") != "derived"
             for f in v] or [f for v in features.values() for f in v]
    allf = np.concatenate(basis)
    mu, sd = allf.mean(axis=0), allf.std(axis=0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    # full covariances need few dimensions: project the z-scored features on their leading
    # principal components (``hd_components``)
    _, _, Vt = np.linalg.svd((allf - mu) / sd, full_matrices=False)
    P = Vt[: cfg["hd_components"]]
    z = {k: [((f - mu) / sd) @ P.T for f in v] for k, v in features.items()}
    dance = DanceFigureModels(min_covar=cfg["hd_min_covar"]).fit(z, trajectories)
    dance.feature_mean_, dance.feature_scale_, dance.components_ = mu, sd, P
    dance.sources_ = {k: dict(v) for k, v in sources.items() if k in dance.labels_}
    return dance


_JOBS: dict = {}  # what forked training workers read (set just before the pool starts)


def _run_part(name: str):
    """Fit one part → ``(model, seconds)``."""
    import time

    from threadpoolctl import threadpool_limits

    j = _JOBS
    t = time.perf_counter()
    with threadpool_limits(1):
        if name == "style classifier":
            m = _fit_style(j["style_songs"], j["cfg"])
        elif name == "measure models H^m":
            m = _fit_measure(j["songs"], j["cfg"])
        elif name == "exchangeable figures X":
            m = _fit_exchange(j["songs"], j["cfg"])
        else:
            m = fit_dance(j["features"], j["trajectories"], j["cfg"], j["sources"])
    return m, round(time.perf_counter() - t, 2)


def _run_named_part(name: str):
    return name, _run_part(name)


def train_model(songs: list[SongData], config: dict | None = None, dance_features=None,
                dance_trajectories=None, progress=None, n_jobs: int = 1,
                dance_sources: dict | None = None) -> DanceModel:
    """Fit the style classifier, H^m, C and X on ``songs`` (and H^d on ``dance_features``,
    ``label → list of (n, d) arrays``, when given, with ``dance_sources`` saying where each
    figure's motion came from, see :func:`livedance.learn.derive.motion_training_data`).
    Songs without figures (music of a known style only) train the style classifier alone.
    ``progress(step_name)`` is called per part; ``n_jobs = 2`` fits the parts in two forked
    processes (results are identical).
    """
    import multiprocessing as mp

    cfg = dict(DEFAULT_CONFIG)
    cfg.update(config or {})
    tick = progress or (lambda name: None)
    style_songs = songs
    songs = [s for s in songs if s.perf.figures]
    if not songs:
        raise ValueError("no song with figures to train on")
    perfs = [s.perf for s in songs]
    parts = ["style classifier", "measure models H^m", "exchangeable figures X"]
    if dance_features:
        parts.insert(0, "dance figure models H^d")
    _JOBS.update(songs=songs, style_songs=style_songs, cfg=cfg, features=dance_features,
                 trajectories=dance_trajectories, sources=dance_sources)
    fitted: dict = {}
    seconds: dict = {}
    try:
        if n_jobs > 1 and "fork" in mp.get_all_start_methods():
            # forked workers that leave Ctrl-C to this process (livedance.pool)
            for name, (m, secs) in pool_imap(_run_named_part, parts, n_jobs, ordered=False):
                fitted[name], seconds[name] = m, secs
                tick(name)
        else:
            for name in parts:
                fitted[name], seconds[name] = _run_part(name)
                tick(name)
    finally:
        _JOBS.clear()
    choreo = ChoreographyModel(order=cfg["ngram_order"], alpha=cfg["bigram_alpha"],
                               min_beats=cfg["min_beats"],
                               max_beats=cfg["max_beats"]).fit(
        [[(lab, nb) for lab, _, nb in song_labels(p)] for p in perfs], [p.style for p in perfs])
    tick("choreography model C")
    if dance_sources:
        derived_lengths(choreo, dance_sources)

    meters = {}
    for st in sorted({p.style for p in perfs}):
        ms = [int(np.max(p.beat_in_bar)) for p in perfs if p.style == st and len(p.beat_in_bar)]
        meters[st] = Counter(ms).most_common(1)[0][0] if ms else 4
    positions = learn_positions(perfs, cfg["position_share"])
    info = {"n_songs": len(songs), "songs": [p.id for p in perfs],
            "style_only_songs": [s.perf.id for s in style_songs if not s.perf.figures],
            "hold_label": HOLD, "n_labels": len(choreo.labels_), "part_seconds": seconds}
    return DanceModel(cfg, fitted["style classifier"], fitted["measure models H^m"], choreo,
                      fitted["exchangeable figures X"], meters, positions,
                      fitted.get("dance figure models H^d"), info)


def derived_lengths(choreo: ChoreographyModel, sources: dict) -> None:
    """A figure with derived motion (:mod:`livedance.learn.derive`) has one step on each of its
    ``n_beats``: C's length model ``P(n | figure)`` is set to that length alone for it (the
    smoothed model would let a 3-step figure be stretched over 12 beats — a step every four —
    which a choreography decoded without hearing the music, as live, prefers: one long figure
    costs one transition)."""
    pos = {lab: i for i, lab in enumerate(choreo.labels_)}
    durs = list(np.asarray(choreo.durations_).tolist())
    for lab, src in sources.items():
        n = int(src.get("n_beats", 0)) if src.get("kind") == "derived" else 0
        if lab in pos and n in durs:
            row = np.full(len(durs), -np.inf)
            row[durs.index(n)] = 0.0
            choreo.log_dur_[pos[lab]] = row


def segments_to_json(segments: list[Segment], beats: np.ndarray, first_beat: int = 0) -> list[dict]:
    """Figures as the JSON rows of ``livedance choreograph`` (beats counted from ``first_beat``)."""
    return [{"label": display_label(s.label), "start_beat": int(s.start_beat - first_beat),
             "n_beats": int(s.n_beats),
             "start_s": round(beat_time(beats, s.start_beat), 3),
             "end_s": round(beat_time(beats, s.end_beat), 3)} for s in segments]
