"""Marker colour models in (Cr, Cb) and marker detection in a search window (thesis §3.1.1,
§3.1.2).

Each marker's chrominance is a Gaussian ``(mu, Sigma)`` over (Cr, Cb) learnt from a pixel
neighbourhood of its labelled point, one per view (cameras differ in white balance and
lighting).  In a frame, the pixels of the marker's search window whose Mahalanobis distance to
``(mu, Sigma)`` is below a threshold are its candidates; with at least ``min_pixels`` of them
the marker is visible in that view, at their mean.

One addition to the thesis: the candidates are split into connected blobs, and only the blob
nearest the predicted position (with any blob within a marker radius of it) is kept, so that a
second marker of a similar colour entering the window does not drag the mean towards it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from livedance.errors import LivedanceError


def to_crcb(bgr: np.ndarray, normalise: float = 0.0) -> np.ndarray:
    """BGR ``(..., 3)`` uint8 -> (Cr, Cb) ``(..., 2)`` float32 (OpenCV's full-range YCrCb).

    ``normalise`` > 0: chrominance divided by luma, ``128 + (C - 128) * 128 / max(Y,
    normalise)``, so that the shaded side of a ball has the colour of its lit side (plain YCrCb
    chroma shrinks towards grey with the light); ``normalise`` is the darkest luma divided by,
    which keeps the noise of dark pixels from being amplified."""
    ycc = cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2YCrCb)
    c = ycc[..., 1:3].astype(np.float32)
    if normalise > 0:
        y = np.maximum(ycc[..., 0:1].astype(np.float32), normalise)
        c = 128.0 + (c - 128.0) * (128.0 / y)
    return c


@dataclass
class ColourModel:
    """Per-marker, per-view (Cr, Cb) Gaussians.

    Attributes
    ----------
    mean_ : ndarray, shape (n_markers, n_views, 2)
    cov_ : ndarray, shape (n_markers, n_views, 2, 2)
    icov_ : ndarray, shape (n_markers, n_views, 2, 2), inverse covariances
    learnt_ : ndarray of bool, shape (n_markers, n_views), learnt from a label in that view
        (else the mean of the views that were labelled)
    """

    mean_: np.ndarray
    cov_: np.ndarray
    icov_: np.ndarray
    learnt_: np.ndarray


def neighbourhood_colours(crcb: np.ndarray, xy: np.ndarray, radius: float,
                          r0: float = 0.0) -> np.ndarray:
    """(Cr, Cb) of the pixels at a distance in ``[r0, radius]`` px of ``xy`` (x, y), (k, 2)."""
    h, w = crcb.shape[:2]
    r = int(np.ceil(radius))
    x0, y0 = int(round(xy[0])), int(round(xy[1]))
    ys, xs = np.mgrid[max(0, y0 - r):min(h, y0 + r + 1), max(0, x0 - r):min(w, x0 + r + 1)]
    d2 = (xs - xy[0]) ** 2 + (ys - xy[1]) ** 2
    keep = (d2 <= radius ** 2) & (d2 >= r0 ** 2)
    return crcb[ys[keep], xs[keep]].reshape(-1, 2)


def fit_gaussian(c: np.ndarray, surround: np.ndarray | None = None, min_std: float = 2.0,
                 keep: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """``(mu (2,), Sigma (2, 2))`` of the marker's colour samples ``c (k, 2)``.

    A click on a small marker also takes in its edge and some background: with ``surround``
    (colours of a ring around the neighbourhood) only the ``keep`` fraction of samples that
    stand out most from the ring's median colour are used, the marker being by definition
    what differs from its surroundings.  ``min_std`` floors the standard deviation
    (quantisation, compression and sensor noise a few clean samples do not show).
    """
    s = c
    if surround is not None and len(surround) and len(c) >= 4:
        bg = np.median(surround, axis=0)
        d = np.linalg.norm(c - bg, axis=1)
        s = c[d >= np.quantile(d, 1.0 - keep)]
    mu = s.mean(axis=0)
    cov = np.cov(s.T) if len(s) > 1 else np.zeros((2, 2))
    return mu, cov + np.eye(2) * min_std ** 2


def surround_match(crcb: np.ndarray, xy: np.ndarray, mean: np.ndarray, icov: np.ndarray,
                   inner: float, threshold: float = 3.0) -> float:
    """Fraction of the pixels in the ring from ``inner`` to 2 ``inner`` px around ``xy`` (x, y)
    whose (Cr, Cb) is within Mahalanobis distance ``threshold`` of the Gaussian ``(mean (2,),
    icov (2, 2))``: near 0 for a marker's colour, large for a model of the background."""
    ring = neighbourhood_colours(crcb, xy, 2 * inner, inner)
    if not len(ring):
        return 0.0
    c = ring - mean
    d2 = np.einsum("ki,ij,kj->k", c, icov, c)
    return float(np.mean(d2 < threshold * threshold))


def learn_colours(images: list[np.ndarray], pixels: np.ndarray, radius: float = 3.0,
                  min_std: float = 2.0, names: list[str] | None = None,
                  normalise: float = 0.0, max_surround: float = 1.0,
                  threshold: float = 3.0, apparent_radius: np.ndarray | None = None
                  ) -> ColourModel:
    """Learn the Gaussians from the labelled frame.

    Parameters
    ----------
    images : N BGR images of the labelled frame
    pixels : ndarray, shape (n_markers, n_views, 2), labelled pixels, NaN where unlabelled
    radius : neighbourhood radius around each labelled pixel, px; the ring from 2 to 3 times
        it is the surroundings the marker must stand out from (:func:`fit_gaussian`)
    normalise : luma normalisation of the chrominance (:func:`to_crcb`)
    max_surround : a view's Gaussian that takes in more than this fraction of a ring around
        its label just outside the marker (:func:`surround_match`, at ``threshold``) learnt the
        background, not the marker (a label on a ball a few pixels wide or half hidden): it is
        treated as unlabelled, unless every view's is (then the one that matches least is
        kept); 1 keeps every view's
    threshold : Mahalanobis distance of a marker pixel (the detection's)
    apparent_radius : ndarray, shape (n_markers, n_views), px, the marker's radius in each
        view (NaN where unknown); the ring starts at 1.5 times it plus 2 px, and at least at
        2 ``radius``
    """
    m, n = pixels.shape[:2]
    mean = np.zeros((m, n, 2))
    cov = np.zeros((m, n, 2, 2))
    learnt = np.zeros((m, n), bool)
    crcb = [to_crcb(img, normalise) for img in images]
    for i in range(m):
        for v in range(n):
            if np.all(np.isfinite(pixels[i, v])):
                c = neighbourhood_colours(crcb[v], pixels[i, v], radius)
                ring = neighbourhood_colours(crcb[v], pixels[i, v], 3 * radius, 2 * radius)
                if len(c):
                    mean[i, v], cov[i, v] = fit_gaussian(c, ring, min_std)
                    learnt[i, v] = True
        if max_surround < 1.0 and learnt[i].any():
            frac = np.full(n, np.inf)
            for v in np.nonzero(learnt[i])[0]:
                inner = 2.0 * radius
                if apparent_radius is not None and np.isfinite(apparent_radius[i, v]):
                    inner = max(inner, 1.5 * float(apparent_radius[i, v]) + 2.0)
                frac[v] = surround_match(crcb[v], pixels[i, v], mean[i, v],
                                         np.linalg.inv(cov[i, v]), inner, threshold)
            bad = learnt[i] & (frac > max_surround)
            if not (learnt[i] & ~bad).any():
                bad[int(np.argmin(frac))] = False
            learnt[i] &= ~bad
        if not learnt[i].any():
            nm = names[i] if names else str(i)
            raise LivedanceError(f"labels: marker {nm} has no labelled pixel to learn its colour")
        for v in np.nonzero(~learnt[i])[0]:
            mean[i, v] = mean[i, learnt[i]].mean(axis=0)
            cov[i, v] = cov[i, learnt[i]].mean(axis=0)
    return ColourModel(mean, cov, np.linalg.inv(cov), learnt)


@dataclass
class Detection:
    """A marker in one view: ``xy`` (2,) px (mean of the kept candidates, NaN if not
    visible), ``count`` kept candidates, ``total`` candidates in the window, ``mask`` the
    window's candidate mask (kept blobs only) for the review drawing."""

    xy: np.ndarray
    count: int
    total: int
    mask: np.ndarray | None = None


def detect(bgr: np.ndarray, window: tuple[int, int, int, int], mean: np.ndarray,
           icov: np.ndarray, threshold: float = 3.0, min_pixels: int = 4,
           predicted: np.ndarray | None = None, merge_radius: float = 4.0,
           max_pixels: int | None = None, disc_radius: float = 0.0,
           keep_mask: bool = False) -> Detection:
    """Find one marker in ``window`` = ``(x0, y0, x1, y1)`` (half-open, clipped to the image)
    of a BGR image (see :func:`detect_crcb`)."""
    x0, y0, x1, y1 = window
    if x1 <= x0 or y1 <= y0:
        return Detection(np.array([np.nan, np.nan]), 0, 0)
    return detect_crcb(to_crcb(bgr[y0:y1, x0:x1]), (x0, y0), window, mean, icov, threshold,
                       min_pixels, predicted, merge_radius, max_pixels, disc_radius, keep_mask)


def detect_crcb(crcb: np.ndarray, origin: tuple[int, int], window: tuple[int, int, int, int],
                mean: np.ndarray, icov: np.ndarray, threshold: float = 3.0,
                min_pixels: int = 4, predicted: np.ndarray | None = None,
                merge_radius: float = 4.0, max_pixels: int | None = None,
                disc_radius: float = 0.0, keep_mask: bool = False) -> Detection:
    """Find one marker in ``window`` = ``(x0, y0, x1, y1)`` (image pixels, half-open) of a
    (Cr, Cb) float32 image region ``crcb`` whose top-left pixel is ``origin`` (x, y) of the
    image (the region must hold the window).

    ``threshold``: Mahalanobis distance (not squared) below which a pixel is a candidate;
    ``predicted``: (x, y) px the blob nearest to which is kept (default the window centre);
    ``merge_radius``: px, blobs whose centroid is this close to the kept one are merged in;
    ``max_pixels``: a kept blob larger than this is not a marker (a garment or the background
    of the marker's colour) and the marker is not visible;
    ``disc_radius``: px, > 0 to settle the centre by mean shift over the kept candidates within
    this distance (the marker's apparent radius plus a margin), counting only those.
    """
    x0, y0, x1, y1 = window
    nan = np.array([np.nan, np.nan])
    if x1 <= x0 or y1 <= y0:
        return Detection(nan, 0, 0)
    ox, oy = origin
    c = crcb[y0 - oy:y1 - oy, x0 - ox:x1 - ox] - mean.astype(np.float32)
    c0, c1 = c[..., 0], c[..., 1]
    d2 = float(icov[0, 0]) * c0 * c0 + float(2 * icov[0, 1]) * c0 * c1 \
        + float(icov[1, 1]) * c1 * c1
    mask = (d2 < threshold * threshold).view(np.uint8)
    total = int(np.count_nonzero(mask))
    if total < min_pixels:
        return Detection(nan, total, total, mask.copy() if keep_mask else None)
    n, lab, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n > 2:
        p = (np.array([(x1 - x0 - 1) / 2, (y1 - y0 - 1) / 2]) if predicted is None
             else np.asarray(predicted, float) - (x0, y0))
        cc = cents[1:]
        dist = np.linalg.norm(cc - p, axis=1)
        seed = int(np.argmin(dist))
        near = np.linalg.norm(cc - cc[seed], axis=1) <= merge_radius
        keep = np.nonzero(near)[0] + 1
        areas = stats[keep, cv2.CC_STAT_AREA].astype(float)
        count = int(areas.sum())
        xy = (cc[keep - 1] * areas[:, None]).sum(axis=0) / max(count, 1)
        if keep_mask or disc_radius:
            mask = np.isin(lab, keep).astype(np.uint8)
    else:
        count = total
        xy = cents[1]
    if max_pixels is not None and count > max_pixels:
        return Detection(nan, count, total, mask.copy() if keep_mask else None)
    if disc_radius and count >= min_pixels:
        # mean shift with a disc the marker's apparent size: a blob of its colour touching it
        # (a hand, clothing, a marker of a similar paint) no longer drags the centre away
        ys, xs = np.nonzero(mask)
        pts = np.stack([xs, ys], 1).astype(float)
        for _ in range(4):
            inside = np.sum((pts - xy) ** 2, axis=1) <= disc_radius ** 2
            if not inside.any():
                break
            new = pts[inside].mean(axis=0)
            done = np.abs(new - xy).max() < 0.05
            xy = new
            if done:
                break
        count = int(inside.sum())
    if count < min_pixels:
        return Detection(nan, count, total, mask.copy() if keep_mask else None)
    return Detection(xy + (x0, y0), count, total, mask.copy() if keep_mask else None)
