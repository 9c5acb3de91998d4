"""Marker labels: each marker's pixel in a frame of every view (thesis §3.1.1), as a JSON file
or clicked in a small window.

The first label set initialises the tracker (its frame is where tracking starts); later sets
are corrections: from that frame on the named markers are searched around the given pixels
again, as the thesis' tool let a user correct the tracking.  File::

    {"livedance_labels": 1,
     "frames": [
       {"frame": 0, "markers": {"LKNE": [[312.5, 240.0], null, [101.0, 388.2], [455.0, 201.0]],
                                "RKNE": [...], ...}},
       {"frame": 250, "markers": {"LWRA": [null, [220.0, 130.5], [330.0, 95.0], null]}}
     ]}

One ``[x, y]`` pixel (or ``null``: not visible) per view, in the order the videos are given.
The single-set form ``{"frame": 0, "markers": {...}}`` is accepted too.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file

LABELS_VERSION = 1


@dataclass
class LabelSet:
    """The clicked pixels of one frame: ``pixels[name]`` ``(n_views, 2)`` px, NaN where the
    marker was not labelled in a view."""

    frame: int
    pixels: dict[str, np.ndarray]


@dataclass
class Labels:
    """All label sets of a take: :attr:`initial` and the later corrections."""

    names: list[str]
    sets: list[LabelSet]
    source: Path | None = None
    n_views: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def initial(self) -> LabelSet:
        """The first label set (the frame tracking starts from)."""
        return self.sets[0]

    @property
    def corrections(self) -> dict[int, LabelSet]:
        """The later label sets by frame: corrections applied from that frame on."""
        return {s.frame: s for s in self.sets[1:]}

    def initial_array(self) -> np.ndarray:
        """Initial pixels as ``(n_markers, n_views, 2)``, NaN where unlabelled."""
        return np.stack([self.initial.pixels[n] for n in self.names])

    def with_correction(self, s: LabelSet) -> Labels:
        """A copy with ``s`` added (replacing a correction at the same frame; a set at the
        initial frame updates the initial pixels of the markers it names)."""
        sets = [LabelSet(x.frame, dict(x.pixels)) for x in self.sets]
        if s.frame == sets[0].frame:
            sets[0].pixels.update(s.pixels)
        else:
            sets = [x for x in sets if x.frame != s.frame] + [s]
            sets = [sets[0]] + sorted(sets[1:], key=lambda x: x.frame)
        return Labels(list(self.names), sets, self.source, self.n_views, dict(self.extra))


def _pixels(v, where: str) -> np.ndarray:
    if not isinstance(v, list) or not v:
        raise LivedanceError(f"{where}: expected a list with one [x, y] or null per view")
    out = np.full((len(v), 2), np.nan)
    for i, xy in enumerate(v):
        if xy is None:
            continue
        if (not isinstance(xy, list) or len(xy) != 2
                or not all(isinstance(c, (int, float)) and np.isfinite(c) for c in xy)):
            raise LivedanceError(f"{where}[{i}]: expected [x, y] pixels or null")
        out[i] = xy
    return out


def parse_labels(doc, where: str = "labels") -> Labels:
    """Validate a labels document (see the module doc) -> :class:`Labels`."""
    if not isinstance(doc, dict):
        raise LivedanceError(f"{where}: expected an object at the top level")
    if "frames" in doc:
        entries = doc["frames"]
    elif "markers" in doc:
        entries = [doc]
    else:
        raise LivedanceError(f"{where}: needs 'frames' (a list of label sets) or 'markers'")
    if not isinstance(entries, list) or not entries:
        raise LivedanceError(f"{where}: 'frames' must be a non-empty list")
    sets, names, n_views = [], None, None
    for k, e in enumerate(entries):
        w = f"{where}: frames[{k}]"
        if not isinstance(e, dict) or not isinstance(e.get("markers"), dict) or not e["markers"]:
            raise LivedanceError(f"{w}: needs a non-empty 'markers' object")
        fr = e.get("frame", 0)
        if not isinstance(fr, int) or fr < 0:
            raise LivedanceError(f"{w}: 'frame' must be a non-negative integer")
        pix = {}
        for name, v in e["markers"].items():
            a = _pixels(v, f"{w}.markers.{name}")
            if n_views is None:
                n_views = len(a)
            elif len(a) != n_views:
                raise LivedanceError(f"{w}.markers.{name}: {len(a)} views but the first marker "
                                     f"has {n_views}")
            pix[str(name)] = a
        if names is None:
            names = list(pix)
        else:
            unknown = [n for n in pix if n not in names]
            if unknown:
                raise LivedanceError(f"{w}: marker(s) {', '.join(unknown)} not in the first "
                                     f"label set")
        sets.append(LabelSet(fr, pix))
    first = sets[0].frame
    later = [s.frame for s in sets[1:]]
    if any(f <= first for f in later) or len(set(later)) != len(later):
        raise LivedanceError(f"{where}: corrections must come after the first label set "
                             f"(frame {first}), one set per frame")
    extra = {k: v for k, v in doc.items() if k not in ("frames", "markers", "frame",
                                                        "livedance_labels")}
    return Labels(names, [sets[0]] + sorted(sets[1:], key=lambda s: s.frame), None,
                  int(n_views), extra)


def read_labels(path: str | os.PathLike) -> Labels:
    """Read a labels JSON file (see the module doc)."""
    p = check_readable_file(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise LivedanceError(f"{p}: not valid JSON ({exc})") from exc
    lab = parse_labels(doc, str(p))
    lab.source = p
    return lab


def labels_document(labels: Labels) -> dict:
    """The JSON document of ``labels`` (what :func:`write_labels` writes): pixels rounded to
    0.01 px, ``null`` where a marker is not labelled in a view."""

    def row(a):
        return [None if not np.all(np.isfinite(xy)) else [round(float(xy[0]), 2),
                                                            round(float(xy[1]), 2)] for xy in a]

    doc = {"livedance_labels": LABELS_VERSION, **labels.extra, "frames": [
        {"frame": s.frame, "markers": {n: row(s.pixels[n]) for n in labels.names
                                       if n in s.pixels}} for s in labels.sets]}
    return doc


def write_labels(path: str | os.PathLike, labels: Labels) -> Path:
    """Write ``labels`` atomically as JSON."""
    p = Path(path)
    atomic_write_bytes(p, (json.dumps(labels_document(labels), indent=1) + "\n").encode())
    return p


def check_labels(labels: Labels, sizes: list[tuple[int, int]], names: list[str] | None = None,
                 n_frames: int = 0) -> None:
    """Check labels against the videos: one entry per view, every pixel inside its image,
    every marker labelled in at least two views of the first set, frames inside the take."""
    where = labels.source or "labels"
    if labels.n_views != len(sizes):
        raise LivedanceError(f"{where}: labels give {labels.n_views} view(s) per marker but "
                             f"{len(sizes)} video(s) are given")
    for s in labels.sets:
        if n_frames and s.frame >= n_frames:
            raise LivedanceError(f"{where}: label set at frame {s.frame} but the take has "
                                 f"{n_frames} frames")
        for name, a in s.pixels.items():
            for v, (xy, (w, h)) in enumerate(zip(a, sizes)):
                if np.all(np.isfinite(xy)) and not (0 <= xy[0] <= w - 1 and 0 <= xy[1] <= h - 1):
                    raise LivedanceError(
                        f"{where}: marker {name} at ({xy[0]:g}, {xy[1]:g}) in view {v} (frame "
                        f"{s.frame}) is outside the {w}x{h} image")
    for name, a in labels.initial.pixels.items():
        k = int(np.all(np.isfinite(a), axis=1).sum())
        if k < 2:
            raise LivedanceError(f"{where}: marker {name} is labelled in {k} view(s) of frame "
                                 f"{labels.initial.frame}; it must be seen in at least two "
                                 f"views to be placed in 3D")
    if names is not None:
        missing = [n for n in names if n not in labels.names]
        if missing:
            raise LivedanceError(f"{where}: no labels for marker(s) {', '.join(missing)}")


# ---------------------------------------------------------------------------------------------
# the click window


def click_labels(images: list[np.ndarray], names: list[str], frame: int = 0,
                 title: str = "livedance capture: label the markers",
                 overlays: list[np.ndarray] | None = None, max_size=(1280, 720),
                 events: Iterable | None = None) -> LabelSet:
    """Click each marker in every view of one frame in a small window (pygame).

    The window shows view 1 and asks for the markers in turn: left click places it, right click
    or ``n`` says it is not visible in this view, Backspace undoes the last click, Escape
    aborts.  Then view 2, and so on.

    Parameters
    ----------
    images : N BGR images ``(H, W, 3)`` uint8 of the frame (``overlays``, if given, are shown
        instead, e.g. the review drawing of the tracker's state at this frame)
    names : the markers to label, in order
    events : an iterable of pygame events used instead of the window's event queue (tests)

    Returns the :class:`LabelSet` of the clicks.  Needs a display (``SDL_VIDEODRIVER=dummy``
    runs it without one, for tests).
    """
    import pygame  # the window is optional: only --label needs pygame's display

    shown = overlays if overlays is not None else images
    pygame.display.init()
    pygame.font.init()
    try:
        h0, w0 = shown[0].shape[:2]
        scale = min(1.0, max_size[0] / w0, (max_size[1] - 40) / h0)
        W, H = int(w0 * scale), int(h0 * scale)
        screen = pygame.display.set_mode((W, H + 40))
        pygame.display.set_caption(title)
        font = pygame.font.Font(None, 24)
        out = {n: np.full((len(images), 2), np.nan) for n in names}
        queue = iter(events) if events is not None else None
        v, k = 0, 0
        history: list[tuple[int, int]] = []
        while v < len(images):
            img = shown[v][:, :, ::-1]
            surf = pygame.image.frombuffer(np.ascontiguousarray(img).tobytes(), (w0, h0), "RGB")
            if scale != 1.0:
                surf = pygame.transform.smoothscale(surf, (W, H))
            screen.fill((20, 20, 20))
            screen.blit(surf, (0, 40))
            for n in names[:k]:
                xy = out[n][v]
                if np.all(np.isfinite(xy)):
                    c = (int(xy[0] * scale), int(xy[1] * scale) + 40)
                    pygame.draw.circle(screen, (0, 255, 0), c, 4, 1)
                    screen.blit(font.render(n, True, (0, 255, 0)), (c[0] + 5, c[1] - 8))
            msg = (f"frame {frame}  view {v + 1}/{len(images)}: click {names[k]}   "
                   f"(right click / n: not visible, Backspace: undo, Esc: abort)")
            screen.blit(font.render(msg, True, (255, 255, 255)), (8, 10))
            pygame.display.flip()
            if queue is not None:
                ev = next(queue, None)
                if ev is None:
                    raise LivedanceError("label window: the events ran out before every marker "
                                         "was labelled")
                evs = [ev]
            else:
                evs = [pygame.event.wait()]
            for ev in evs:
                step = None
                if ev.type == pygame.QUIT or (ev.type == pygame.KEYDOWN
                                              and ev.key == pygame.K_ESCAPE):
                    raise LivedanceError("label window closed before every marker was labelled")
                if ev.type == pygame.MOUSEBUTTONDOWN and ev.button == 1 and ev.pos[1] >= 40:
                    out[names[k]][v] = (ev.pos[0] / scale, (ev.pos[1] - 40) / scale)
                    step = 1
                elif ((ev.type == pygame.MOUSEBUTTONDOWN and ev.button == 3)
                      or (ev.type == pygame.KEYDOWN and ev.key == pygame.K_n)):
                    out[names[k]][v] = np.nan
                    step = 1
                elif ev.type == pygame.KEYDOWN and ev.key == pygame.K_BACKSPACE and history:
                    v, k = history.pop()
                    out[names[k]][v] = np.nan
                if step:
                    history.append((v, k))
                    k += 1
                    if k == len(names):
                        v, k = v + 1, 0
        return LabelSet(frame, out)
    finally:
        pygame.display.quit()
