"""Beat files: ``time_s<TAB>beat_in_bar`` per line (1 = downbeat), as ``livedance beats``
writes them and the corpora carry them."""

from __future__ import annotations

import os

import numpy as np

from livedance.errors import LivedanceError, check_readable_file


def read_beats(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``.beats`` file: ``(times_s (n,), beat_in_bar (n,) int)``.

    Accepts one column (times only; ``beat_in_bar`` is then all zeros) or two.  Times must be
    finite and strictly increasing.
    """
    p = check_readable_file(path)
    rows = []
    for ln, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        try:
            t = float(parts[0])
            b = int(float(parts[1])) if len(parts) > 1 else 0
        except ValueError as exc:
            raise LivedanceError(f"{p}: line {ln}: expected 'time_s<TAB>beat_in_bar'") from exc
        rows.append((t, b))
    if not rows:
        raise LivedanceError(f"{p}: no beats in file")
    arr = np.array(rows, dtype=float)
    t, b = arr[:, 0], arr[:, 1].astype(int)
    if not np.all(np.isfinite(t)):
        raise LivedanceError(f"{p}: non-finite beat time")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1
        raise LivedanceError(f"{p}: beat times not increasing (beat {i + 1} at {t[i]:.3f} s)")
    return t, b
