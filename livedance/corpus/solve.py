"""A C3D capture solved to the livedance skeleton (markers → joint centres → angles), cached.

Solving is the slow step of loading a corpus; its results are cached per file content and
solver version (:mod:`livedance.corpus.cache`), so a second load only reads ``.npz`` files.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

import numpy as np

from livedance.corpus import cache
from livedance.data.c3d import MocapWarning, read_c3d
from livedance.motion import mocap
from livedance.motion.mocap import REQUIRED, SolvedCapture, solve
from livedance.motion.skeleton import Skeleton, canonical_skeleton

#: Bump when the solver changes what it computes.
SOLVER_VERSION = "1"


def solver_tag() -> str:
    """Cache tag: solver version plus a hash of the skeleton definition and solver constants."""
    consts = (mocap.KNEE_OFFSET, mocap.ANKLE_OFFSET, mocap.ELBOW_OFFSET, mocap.SHOULDER_DROP)
    h = hashlib.sha1((canonical_skeleton().to_json() + repr(consts)).encode()).hexdigest()[:12]
    return f"mocap-v{SOLVER_VERSION}-{h}"


def solve_capture(path: str | os.PathLike, use_cache: bool = True,
                  cache_path: str | os.PathLike | None = None):
    """Read and solve one C3D capture → :class:`~livedance.motion.mocap.SolvedCapture`
    (``targets`` is ``None`` when it came from the cache).  Repairs are warned about either way.
    """
    p = Path(path)
    d = cache.cache_dir(cache_path) if use_cache else None
    use_cache = d is not None  # LIVEDANCE_CACHE=off, or no home: nothing is cached
    key = cache.file_key(p, solver_tag()) if use_cache else ""
    if use_cache:
        z = cache.load(d, key, "solved")
        if z is not None:
            try:
                sk = Skeleton([str(x) for x in z["names"]], z["parents"], z["offsets"],
                              [str(x) for x in z["orders"]], name=str(z["name"]))
                notes = tuple(str(x) for x in z["notes"])
                for n in notes:
                    warnings.warn(n, MocapWarning, stacklevel=2)
                return SolvedCapture(sk, z["angles"], None, z["error"].astype(float),
                                     float(z["fps"]), notes)
            except (KeyError, ValueError):
                pass  # stale layout: recompute
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MocapWarning)
        markers = read_c3d(p, required=REQUIRED)
        solved = solve(markers, name=p.stem)
    notes = tuple(dict.fromkeys(str(w.message) for w in caught
                                if issubclass(w.category, MocapWarning)))
    for n in notes:
        warnings.warn(n, MocapWarning, stacklevel=2)
    solved.notes = notes
    if use_cache:
        sk = solved.skeleton
        cache.save(d, key, "solved", {
            "angles": solved.angles, "error": solved.error.astype(np.float32),
            "names": np.array(sk.names), "parents": sk.parents, "offsets": sk.offsets,
            "orders": np.array(sk.orders), "name": np.array(sk.name),
            "fps": np.array(solved.fps), "notes": np.array(notes, dtype=str),
        })
    return solved
