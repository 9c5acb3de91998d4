"""The ``.ldm`` model file: a zip of ``.npy`` arrays plus a JSON metadata member, no pickle.

Layout: an ``np.savez_compressed`` archive whose member ``__meta__`` is the UTF-8 JSON
metadata (as a ``uint8`` array) and every other member a numeric array.  The metadata holds
``format`` (``"livedance-model"``), ``version``, the configuration, labels and styles, and a
SHA-256 ``checksum`` over every array's name, dtype, shape and bytes and (version 2) over the
metadata itself, as canonical JSON without the checksum.  Where each motion model's capture came
from (``hd.sources``, UTF-8 JSON) is an array member, so the checksum covers it in either
version.  :func:`load_model` opens it with ``allow_pickle=False``, checks all of that and then
each metadata field's type and range (:func:`validate_meta`), so a wrong, truncated, tampered or
hand-edited file is a one-line :class:`~livedance.errors.LivedanceError` naming the file and the
field.  Version 1 files (whose checksum covers the arrays only) still load, their fields
validated the same way.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
import zipfile
from pathlib import Path

import numpy as np

from livedance import __version__
from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file, display_path
from livedance.learn.choreo import ChoreographyModel
from livedance.learn.dance import DanceFigureModels
from livedance.learn.exchange import ExchangeableFigures
from livedance.learn.hmm import LeftToRightHMM
from livedance.learn.measure import MeasureModels
from livedance.learn.model import DEFAULT_CONFIG, DanceModel
from livedance.learn.style import StyleClassifier

FORMAT = "livedance-model"
VERSION = 2  # 2: the checksum covers the metadata too
READS = (1, 2)


def archive_checksum(arrays: dict[str, np.ndarray], meta: dict | None = None) -> str:
    """SHA-256 over every array (name, dtype, shape, bytes) and, given ``meta``, its canonical
    JSON without the ``checksum`` field."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(a.dtype.str.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    if meta is not None:
        body = {k: v for k, v in meta.items() if k != "checksum"}
        h.update(b"\0__meta__\0")
        h.update(json.dumps(body, sort_keys=True).encode())
    return h.hexdigest()


class FieldError(ValueError):
    """A metadata field of the wrong type or out of range: ``field`` names it."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"field {field}: {problem}")
        self.field = field


def _get(meta: dict, path: str):
    cur = meta
    for part in path.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise FieldError(path, "missing")
        cur = cur[part]
    return cur


def _int(v, field: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise FieldError(field, f"must be an integer from {lo} to {hi}, got {v!r}")
    return v


def _num(v, field: str, lo: float, hi: float, open_lo: bool = False) -> float:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and \
        (lo < v if open_lo else lo <= v) and v <= hi
    if not ok:
        raise FieldError(field, f"must be a number {'>' if open_lo else '>='} {lo:g} and "
                                f"<= {hi:g}, got {v!r}")
    return float(v)


def _labels(v, field: str, nonempty: bool = False) -> list[str]:
    if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v):
        raise FieldError(field, f"must be a list of names, got {_short(v)}")
    if len(set(v)) != len(v):
        raise FieldError(field, "names a label twice")
    if nonempty and not v:
        raise FieldError(field, "must not be empty")
    return v


def _ints(v, field: str, lo: int, hi: int, n: int | None = None) -> list[int]:
    if not isinstance(v, list):
        raise FieldError(field, f"must be a list of integers, got {_short(v)}")
    for i, x in enumerate(v):
        _int(x, f"{field}[{i}]", lo, hi)
    if n is not None and len(v) != n:
        raise FieldError(field, f"has {len(v)} entries for {n} labels")
    return v


def _short(v) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


#: Type and range of each configuration value (``DEFAULT_CONFIG``): (kind, low, high).
CONFIG_RANGES = {
    "pool": ("int", 1, 100), "acoustic_weight": ("num", 0.0, 100.0),
    "position_share": ("num", 0.0, 1.0), "min_beats": ("int", 1, 256),
    "max_beats": ("int", 1, 1024), "hm_n_mix": ("int", 1, 64),
    "hm_states_per_beat": ("num", 0.0, 64.0), "hm_max_states": ("int", 1, 1024),
    "hm_n_iter": ("int", 0, 10000), "style_n_mix": ("int", 1, 64),
    "style_n_states": ("int", 1, 1024), "style_rhythm_weight": ("num", 0.0, 100.0),
    "x_n_frames": ("int", 1, 100000), "x_max_clusters": ("int", 1, 10000),
    "x_min_count": ("int", 0, 100000), "x_min_lift": ("num", 0.0, 1e6),
    "bigram_alpha": ("num", 0.0, 1e6), "ngram_order": ("int", 2, 3),
    "hd_pool": ("int", 1, 100), "hd_min_covar": ("num", 0.0, 1e6),
    "hd_components": ("int", 1, 10000),
}


def validate_meta(meta: dict) -> None:
    """Check the type and range of every metadata field a model is built from; raises
    :class:`FieldError` naming the first bad one (``meters.C``, ``style.n_states``…)."""
    cfg = _get(meta, "config")
    if not isinstance(cfg, dict):
        raise FieldError("config", f"must be an object, got {_short(cfg)}")
    for k, (kind, lo, hi) in CONFIG_RANGES.items():
        if k in cfg:
            f = f"config.{k}"
            _int(cfg[k], f, lo, hi) if kind == "int" else _num(cfg[k], f, lo, hi)
    if "min_beats" in cfg and "max_beats" in cfg and cfg["max_beats"] < cfg["min_beats"]:
        raise FieldError("config.max_beats", "is below config.min_beats")
    styles = _labels(_get(meta, "style.styles"), "style.styles", nonempty=True)
    _int(_get(meta, "style.n_states"), "style.n_states", 1, 1024)
    _int(_get(meta, "style.n_mix"), "style.n_mix", 1, 64)
    _num(_get(meta, "style.segment_s"), "style.segment_s", 0.0, 600.0, open_lo=True)
    _int(_get(meta, "style.pool"), "style.pool", 1, 100)
    _num(_get(meta, "style.rhythm_weight"), "style.rhythm_weight", 0.0, 100.0)
    if isinstance(meta.get("style"), dict) and "octave_error" in meta["style"]:
        _num(meta["style"]["octave_error"], "style.octave_error", 0.0, 0.49)
    _labels(_get(meta, "hm.labels"), "hm.labels")
    c_labels = _labels(_get(meta, "c.labels"), "c.labels")
    style_of = _get(meta, "c.style_of")
    if not isinstance(style_of, dict):
        raise FieldError("c.style_of", f"must be an object, got {_short(style_of)}")
    for lab, st in style_of.items():
        if lab not in c_labels or not isinstance(st, str) or not st:
            raise FieldError(f"c.style_of.{lab}", f"must map a label of c.labels to a style "
                                                  f"code, got {_short(st)}")
    _int(_get(meta, "c.order"), "c.order", 2, 3)
    _num(_get(meta, "c.alpha"), "c.alpha", 0.0, 1e6)
    _labels(_get(meta, "x.labels"), "x.labels")
    _ints(_get(meta, "x.n_clusters"), "x.n_clusters", 0, 100000)
    meters = _get(meta, "meters")
    if not isinstance(meters, dict):
        raise FieldError("meters", f"must be an object, got {_short(meters)}")
    for st, m in meters.items():
        _int(m, f"meters.{st}", 2, 12)
    positions = _get(meta, "positions")
    if not isinstance(positions, dict):
        raise FieldError("positions", f"must be an object, got {_short(positions)}")
    for k, v in positions.items():
        if not (isinstance(k, str) and k.isdigit() and 2 <= int(k) <= 12):
            raise FieldError(f"positions.{k}", "must be keyed by a meter from 2 to 12")
        _ints(v, f"positions.{k}", 0, int(k) - 1)
    info = meta.get("info", {})
    if not isinstance(info, dict):
        raise FieldError("info", f"must be an object, got {_short(info)}")
    hd = meta.get("hd")
    if hd is not None:
        if not isinstance(hd, dict):
            raise FieldError("hd", f"must be an object or null, got {_short(hd)}")
        hd_labels = _labels(_get(meta, "hd.labels"), "hd.labels")
        _ints(_get(meta, "hd.n_states"), "hd.n_states", 1, 100000, len(hd_labels))
        _ints(_get(meta, "hd.candidates"), "hd.candidates", 1, 100000)
        if not isinstance(hd.get("info", {}), dict):
            raise FieldError("hd.info", "must be an object")
    del styles


#: What a motion model's source record (``hd.sources``) may say it is.
SOURCE_KINDS = ("captured", "derived")


def check_sources(sources, labels: list[str]) -> None:
    """Check the ``hd.sources`` records (:mod:`livedance.learn.derive`): an object mapping
    motion-model labels to records with a ``kind`` of :data:`SOURCE_KINDS` and, if given, a
    ``text`` string.  Raises :class:`ValueError` naming the first bad entry.

    Parameters
    ----------
    sources : object
        The decoded JSON of the ``hd.sources`` member.
    labels : list of str
        The motion models' labels (``hd.labels``).
    """
    if not isinstance(sources, dict):
        raise ValueError(f"hd.sources: must be an object, got {_short(sources)}")
    known = set(labels)
    for lab, rec in sources.items():
        if lab not in known:
            raise ValueError(f"hd.sources.{lab}: not a label of hd.labels")
        if not isinstance(rec, dict) or rec.get("kind") not in SOURCE_KINDS:
            raise ValueError(f"hd.sources.{lab}: must be a record whose kind is one of "
                             f"{', '.join(SOURCE_KINDS)}, got {_short(rec)}")
        if not isinstance(rec.get("text", ""), str):
            raise ValueError(f"hd.sources.{lab}.text: must be a string")


def _hmm_arrays(prefix: str, model, out: dict) -> None:
    for k, v in model.to_arrays().items():
        out[f"{prefix}.{k}"] = v


def _hmm_from(prefix: str, arrays) -> object:
    keys = ("startprob_", "transmat_", "weights_", "means_", "covars_", "hyper")
    return LeftToRightHMM.from_arrays({k: arrays[f"{prefix}.{k}"] for k in keys})


def model_to_arrays(model) -> tuple[dict[str, np.ndarray], dict]:
    """Flatten a :class:`~livedance.learn.model.DanceModel` into arrays + JSON metadata."""
    arrays: dict[str, np.ndarray] = {}
    st = model.style
    for i, m in enumerate(st.models_):
        _hmm_arrays(f"style.{i}", m, arrays)
    arrays["style.mean"] = st.mean_
    arrays["style.scale"] = st.scale_
    arrays["style.meter_logp"] = st.meter_logp_
    arrays["style.tempo"] = st.tempo_
    if getattr(st, "floor_", None) is not None:
        arrays["style.floor"] = np.array([st.floor_])
        arrays["style.familiar"] = st.familiar_
    for i, m in enumerate(model.measure.models_):
        _hmm_arrays(f"hm.{i}", m, arrays)
    c = model.choreo
    arrays["c.log_trans"] = c.log_trans_
    arrays["c.log_init"] = c.log_init_
    arrays["c.log_dur"] = c.log_dur_
    arrays["c.durations"] = c.durations_
    arrays["c.trigrams"] = c.trigrams_
    arrays["c.bigram_counts"] = c.bigram_counts_
    arrays["x.indicator"] = model.exchange.indicator_.astype(np.uint8)
    arrays["x.counts"] = model.exchange.counts_
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "livedance": __version__,
        "config": model.config,
        "style": {"styles": st.styles_, "n_states": st.n_states, "n_mix": st.n_mix,
                  "segment_s": st.segment_s, "pool": st.pool,
                  "rhythm_weight": st.rhythm_weight, "octave_error": st.octave_error},
        "hm": {"labels": model.measure.labels_},
        "c": {"labels": c.labels_, "style_of": c.style_of_, "order": c.order,
              "alpha": c.alpha},
        "x": {"labels": model.exchange.labels_, "n_clusters": model.exchange.n_clusters_},
        "meters": model.meters,
        "positions": {str(k): v for k, v in model.positions.items()},
        "info": model.info,
        "hd": None,
    }
    if model.dance is not None:
        d = model.dance
        for i, m in enumerate(d.models_):
            _hmm_arrays(f"hd.{i}", m, arrays)
            arrays[f"hd.{i}.mean_traj"] = d.mean_traj_[i]
        arrays["hd.curves"] = d.curves_
        arrays["hd.feature_mean"] = d.feature_mean_
        arrays["hd.feature_scale"] = d.feature_scale_
        arrays["hd.components"] = d.components_
        sources = getattr(d, "sources_", None)
        if sources:  # where each figure's motion came from: in an array, so the checksum
            # covers it in version 1 files too (their checksum leaves the metadata out)
            arrays["hd.sources"] = np.frombuffer(
                json.dumps(sources, sort_keys=True).encode(), dtype=np.uint8)
        meta["hd"] = {"labels": d.labels_, "n_states": d.n_states_,
                      "candidates": list(d.candidates), "info": getattr(d, "info_", {})}
    return arrays, meta


def save_model(model, path: str | os.PathLike) -> int:
    """Write ``model`` to ``path`` atomically; returns the file size in bytes."""
    arrays, meta = model_to_arrays(model)
    meta = json.loads(json.dumps(meta))  # as it will be read back (tuples → lists…)
    meta["checksum"] = archive_checksum(arrays, meta)
    buf = io.BytesIO()
    blob = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    np.savez_compressed(buf, __meta__=blob, **arrays)
    data = buf.getvalue()
    atomic_write_bytes(path, data)
    return len(data)


def read_archive(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and metadata of an ``.ldm`` file, validated (format, version, checksum, and each
    field's type and range)."""
    p = check_readable_file(path)
    q = display_path(p)
    if not zipfile.is_zipfile(p):
        raise LivedanceError(f"{q}: not a livedance model file (not a zip archive; "
                             f"truncated or wrong file?)")
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise LivedanceError(f"{q}: damaged model file ({str(exc).splitlines()[0]})") from exc
    if "__meta__" not in arrays:
        raise LivedanceError(f"{q}: not a livedance model file (no metadata member)")
    try:
        meta = json.loads(arrays.pop("__meta__").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LivedanceError(f"{q}: damaged model file (metadata is not valid JSON)") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise LivedanceError(f"{q}: not a livedance model file (format "
                             f"{meta.get('format') if isinstance(meta, dict) else '?'!r})")
    version = meta.get("version")
    if isinstance(version, bool) or version not in READS:
        raise LivedanceError(f"{q}: model file version {version} is not supported "
                             f"(this livedance reads versions "
                             f"{', '.join(map(str, READS))}; retrain the model)")
    if meta.get("checksum") != archive_checksum(arrays, meta if version >= 2 else None):
        raise LivedanceError(f"{q}: model file is corrupt or was modified (checksum mismatch)")
    try:
        validate_meta(meta)
    except FieldError as exc:
        raise LivedanceError(f"{q}: invalid model file ({exc})") from exc
    return arrays, meta


def load_model(path: str | os.PathLike):
    """Read a :class:`~livedance.learn.model.DanceModel` from an ``.ldm`` file.

    Configuration values the file does not hold (a model saved before a setting existed) take
    their defaults (:data:`~livedance.learn.model.DEFAULT_CONFIG`)."""
    arrays, meta = read_archive(path)
    p = display_path(path)
    try:
        cfg = {**DEFAULT_CONFIG, **meta["config"]}
        sm = meta["style"]
        style = StyleClassifier(n_states=sm["n_states"], n_mix=sm["n_mix"],
                                segment_s=sm["segment_s"], pool=sm["pool"],
                                rhythm_weight=sm["rhythm_weight"],
                                octave_error=sm.get("octave_error", 0.1))
        style.styles_ = list(sm["styles"])
        style.models_ = [_hmm_from(f"style.{i}", arrays) for i in range(len(style.styles_))]
        style.mean_, style.scale_ = arrays["style.mean"], arrays["style.scale"]
        style.meter_logp_, style.tempo_ = arrays["style.meter_logp"], arrays["style.tempo"]
        floor, fam = arrays.get("style.floor"), arrays.get("style.familiar")
        ok = floor is not None and floor.size == 1 and fam is not None and fam.ndim == 2 \
            and fam.shape[0] == 2 and np.all(np.isfinite(fam)) and np.all(fam[1] > 0)
        if (floor is not None or fam is not None) and not ok:
            raise ValueError("bad style familiarity arrays")
        style.floor_ = float(floor.reshape(-1)[0]) if ok else None
        style.familiar_ = fam if ok else None
        measure = MeasureModels()
        measure.labels_ = list(meta["hm"]["labels"])
        measure.models_ = [_hmm_from(f"hm.{i}", arrays) for i in range(len(measure.labels_))]
        cm = meta["c"]
        choreo = ChoreographyModel(order=cm["order"], alpha=cm["alpha"])
        choreo.labels_, choreo.style_of_ = list(cm["labels"]), dict(cm["style_of"])
        choreo.log_trans_, choreo.log_init_ = arrays["c.log_trans"], arrays["c.log_init"]
        choreo.log_dur_, choreo.durations_ = arrays["c.log_dur"], arrays["c.durations"]
        choreo.trigrams_, choreo.bigram_counts_ = arrays["c.trigrams"], arrays["c.bigram_counts"]
        N = len(choreo.labels_)
        if choreo.log_trans_.shape != (N, N) or choreo.log_init_.shape != (N,):
            raise ValueError("choreography model arrays do not match its labels")
        ex = ExchangeableFigures()
        ex.labels_ = list(meta["x"]["labels"])
        ex.n_clusters_ = list(meta["x"]["n_clusters"])
        ex.indicator_ = arrays["x.indicator"].astype(bool)
        ex.counts_ = arrays["x.counts"]
        dance = None
        if meta.get("hd"):
            hd = meta["hd"]
            dance = DanceFigureModels(candidates=tuple(hd["candidates"]))
            dance.labels_ = list(hd["labels"])
            dance.n_states_ = list(hd["n_states"])
            dance.models_ = [_hmm_from(f"hd.{i}", arrays) for i in range(len(dance.labels_))]
            dance.mean_traj_ = [arrays[f"hd.{i}.mean_traj"] for i in range(len(dance.labels_))]
            dance.curves_ = arrays["hd.curves"]
            dance.feature_mean_ = arrays["hd.feature_mean"]
            dance.feature_scale_ = arrays["hd.feature_scale"]
            dance.components_ = arrays["hd.components"]
            dance.info_ = hd.get("info", {})
            src = arrays.get("hd.sources")
            dance.sources_ = json.loads(src.tobytes().decode()) if src is not None else {}
            check_sources(dance.sources_, dance.labels_)
        meters = {k: int(v) for k, v in meta["meters"].items()}
        positions = {int(k): [int(x) for x in v] for k, v in meta["positions"].items()}
    except (KeyError, ValueError, TypeError, IndexError, np.linalg.LinAlgError) as exc:
        raise LivedanceError(f"{p}: inconsistent model file ({exc})") from exc
    return DanceModel(cfg, style, measure, choreo, ex, meters, positions, dance,
                      meta.get("info", {}))


def default_model_path() -> Path:
    """``$LIVEDANCE_MODEL``, else ``models/default.ldm`` of the source tree (editable install),
    else the copy a regular install puts in ``<prefix>/share/livedance/models``."""
    env = os.environ.get("LIVEDANCE_MODEL")
    if env:
        return Path(env)
    tree = Path(__file__).resolve().parents[2] / "models" / "default.ldm"
    installed = Path(sys.prefix) / "share" / "livedance" / "models" / "default.ldm"
    return tree if tree.exists() or not installed.exists() else installed
