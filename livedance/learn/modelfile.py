"""The ``.ldm`` model file: a zip of ``.npy`` arrays plus a JSON metadata member, no pickle.

Layout: an ``np.savez_compressed`` archive whose member ``__meta__`` is the UTF-8 JSON
metadata (as a ``uint8`` array) and every other member a numeric array.  The metadata holds
``format`` (``"livedance-model"``), ``version``, the configuration, labels and styles, and a
SHA-256 ``checksum`` over every array's name, dtype, shape and bytes.  Where each motion
model's capture came from (``hd.sources``, UTF-8 JSON) is an array member, so the checksum
covers it.  :func:`load_model` opens
it with ``allow_pickle=False`` and checks all of that, so a wrong, truncated or tampered file is
a one-line :class:`~livedance.errors.LivedanceError`.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from livedance import __version__
from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file

FORMAT = "livedance-model"
VERSION = 1


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(a.dtype.str.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _hmm_arrays(prefix: str, model, out: dict) -> None:
    for k, v in model.to_arrays().items():
        out[f"{prefix}.{k}"] = v


def _hmm_from(prefix: str, arrays) -> object:
    from livedance.learn.hmm import LeftToRightHMM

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
                  "rhythm_weight": st.rhythm_weight},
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
            # covers it (the metadata is not checksummed)
            arrays["hd.sources"] = np.frombuffer(
                json.dumps(sources, sort_keys=True).encode(), dtype=np.uint8)
        meta["hd"] = {"labels": d.labels_, "n_states": d.n_states_,
                      "candidates": list(d.candidates), "info": getattr(d, "info_", {})}
    return arrays, meta


def save_model(model, path: str | os.PathLike) -> int:
    """Write ``model`` to ``path`` atomically; returns the file size in bytes."""
    arrays, meta = model_to_arrays(model)
    meta["checksum"] = _checksum(arrays)
    buf = io.BytesIO()
    blob = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    np.savez_compressed(buf, __meta__=blob, **arrays)
    data = buf.getvalue()
    atomic_write_bytes(path, data)
    return len(data)


def read_archive(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and metadata of an ``.ldm`` file, validated (format, version, checksum)."""
    p = check_readable_file(path)
    if not zipfile.is_zipfile(p):
        raise LivedanceError(f"{p}: not a livedance model file (not a zip archive; "
                             f"truncated or wrong file?)")
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise LivedanceError(f"{p}: damaged model file ({str(exc).splitlines()[0]})") from exc
    if "__meta__" not in arrays:
        raise LivedanceError(f"{p}: not a livedance model file (no metadata member)")
    try:
        meta = json.loads(arrays.pop("__meta__").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LivedanceError(f"{p}: damaged model file (metadata is not valid JSON)") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise LivedanceError(f"{p}: not a livedance model file (format "
                             f"{meta.get('format') if isinstance(meta, dict) else '?'!r})")
    if meta.get("version") != VERSION:
        raise LivedanceError(f"{p}: model file version {meta.get('version')} is not supported "
                             f"(this livedance reads version {VERSION}; retrain the model)")
    if meta.get("checksum") != _checksum(arrays):
        raise LivedanceError(f"{p}: model file is corrupt or was modified (checksum mismatch)")
    return arrays, meta


def load_model(path: str | os.PathLike):
    """Read a :class:`~livedance.learn.model.DanceModel` from an ``.ldm`` file."""
    from livedance.learn.choreo import ChoreographyModel
    from livedance.learn.dance import DanceFigureModels
    from livedance.learn.exchange import ExchangeableFigures
    from livedance.learn.measure import MeasureModels
    from livedance.learn.model import DanceModel
    from livedance.learn.style import StyleClassifier

    arrays, meta = read_archive(path)
    p = Path(path)
    try:
        cfg = meta["config"]
        sm = meta["style"]
        style = StyleClassifier(n_states=sm["n_states"], n_mix=sm["n_mix"],
                                segment_s=sm["segment_s"], pool=sm["pool"],
                                rhythm_weight=sm["rhythm_weight"])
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
            if not isinstance(dance.sources_, dict):
                raise ValueError("bad motion sources")
        meters = {k: int(v) for k, v in meta["meters"].items()}
        positions = {int(k): [int(x) for x in v] for k, v in meta["positions"].items()}
    except (KeyError, ValueError, TypeError, IndexError, np.linalg.LinAlgError) as exc:
        raise LivedanceError(f"{p}: inconsistent model file ({exc})") from exc
    return DanceModel(cfg, style, measure, choreo, ex, meters, positions, dance,
                      meta.get("info", {}))


def default_model_path() -> Path:
    """``$LIVEDANCE_MODEL``, else ``models/default.ldm`` of the source tree (editable install),
    else the copy a regular install puts in ``<prefix>/share/livedance/models``."""
    import sys

    env = os.environ.get("LIVEDANCE_MODEL")
    if env:
        return Path(env)
    tree = Path(__file__).resolve().parents[2] / "models" / "default.ldm"
    installed = Path(sys.prefix) / "share" / "livedance" / "models" / "default.ldm"
    return tree if tree.exists() or not installed.exists() else installed
