"""The corpus a manifest describes (:mod:`livedance.data.manifest` reads and checks the
manifest itself): its performances, and its takes read from BVH or solved from C3D."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from livedance.corpus.joints import solve_joint_capture
from livedance.corpus.solve import solve_capture
from livedance.data.corpus import Corpus, FigureTake
from livedance.data.manifest import read_manifest, read_performance
from livedance.errors import LivedanceError
from livedance.motion.bvh import read_bvh
from livedance.motion.mocap import average_skeleton
from livedance.motion.skeleton import canonical_skeleton


def load_manifest(path: str | os.PathLike, progress: bool = True, use_cache: bool = True,
                  cache_path: str | os.PathLike | None = None):
    """Load the corpus a manifest describes (see the module documentation)."""
    p = Path(path)
    data = read_manifest(p)
    base = p.parent
    perfs = [read_performance(q, base, f"{p}: performances[{k}]")
             for k, q in enumerate(data.get("performances", []))]
    takes: dict[str, list[FigureTake]] = {}
    subjects: dict = {}
    bvh_skeleton = None
    solved_cache: dict[tuple, object] = {}
    kinds = set()
    for k, t in enumerate(tqdm(data.get("takes", []), desc="reading takes", unit="take",
                               disable=not progress)):
        where = f"{p}: takes[{k}]"
        f = base / t["file"]
        ext = f.suffix.lower()
        err = None  # the solve's FK error per frame and joint (C3D takes)
        if ext == ".bvh":
            kinds.add("bvh")
            mot = read_bvh(f, units=t.get("units", "m"), like=canonical_skeleton())
            sk, angles, fps = mot.skeleton, mot.angles, mot.fps
            if bvh_skeleton is None:
                bvh_skeleton = sk
            elif (sk.names != bvh_skeleton.names
                  or list(sk.parents) != list(bvh_skeleton.parents)):
                raise LivedanceError(f"{where}: {f.name} has a different hierarchy than the "
                                     f"other BVH takes")
            subj = f.stem
        elif ext == ".c3d":
            kinds.add("c3d")
            key = (f, t.get("markers", "plug-in-gait"))
            if key not in solved_cache:
                if key[1] == "joints":  # livedance capture's joint-marker set
                    solved_cache[key] = solve_joint_capture(f)
                else:
                    solved_cache[key] = solve_capture(f, use_cache=use_cache,
                                                      cache_path=cache_path)
            s = solved_cache[key]
            sk, angles, fps, subj, err = s.skeleton, s.angles, s.fps, f.stem, s.error
        else:
            raise LivedanceError(f"{where}: take file {f.name} is neither .bvh nor .c3d")
        subjects[subj] = sk
        a, b = t.get("frames") or [0, len(angles)]
        if b > len(angles):
            raise LivedanceError(f"{where}: frames [{a}, {b}) outside {f.name} "
                                 f"({len(angles)} frames)")
        label = str(t["label"])
        takes.setdefault(label, []).append(FigureTake(
            label=label, take=str(t.get("take") or f"{label}#{k}"),
            angles=angles[a:b].copy(), fps=float(fps), n_beats=int(t.get("beats", 0)),
            source=f, frames=(a, b), subject=subj,
            fk_rms=None if err is None else float(np.sqrt(np.mean(err[a:b] ** 2)))))
    if kinds == {"bvh", "c3d"} and bvh_skeleton is not None:
        ref = canonical_skeleton()
        if bvh_skeleton.names != ref.names or list(bvh_skeleton.parents) != list(ref.parents):
            raise LivedanceError(f"{p}: BVH takes with a foreign hierarchy cannot be mixed "
                                 f"with C3D takes")
    if "c3d" in kinds:
        skel = average_skeleton([s for s in subjects.values()])
    else:
        skel = bvh_skeleton
    return Corpus(perfs, takes, skel, p.parent, subjects, [])
