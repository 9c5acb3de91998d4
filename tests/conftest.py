"""Shared test fixtures; ``shared_data`` skips cleanly where ../shared/data is absent."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("LIVEDANCE_SHARED", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not (SHARED / "README.md").exists():
        pytest.skip(f"shared data not found at {SHARED} (set LIVEDANCE_SHARED to its path)")
    return SHARED


@pytest.fixture(scope="session")
def shipped() -> Path:
    """The shipped model's path (``models/default.ldm``), or skip where it is absent."""
    from livedance.learn.modelfile import default_model_path

    p = default_model_path()
    if not p.exists():
        pytest.skip(f"no shipped model at {p}")
    return p


@pytest.fixture(scope="module")
def model(shipped):
    """The shipped model, loaded once per test module (a module may change it)."""
    from livedance.learn.modelfile import load_model

    return load_model(shipped)


def _pulse():
    """A running PulseAudio with a fresh null sink, or skip with the reason."""
    if not shutil.which("pactl") or not shutil.which("paplay"):
        pytest.skip("PulseAudio tools (pactl, paplay) not installed")
    if subprocess.run(["pactl", "info"], capture_output=True).returncode != 0:
        pytest.skip("no PulseAudio server running (.ci/run starts one)")
    try:
        import sounddevice as sd
    except (ImportError, OSError):
        pytest.skip("PortAudio not installed")
    if not any(d["name"] == "pulse" for d in sd.query_devices()):
        pytest.skip("PortAudio has no 'pulse' device (install libasound2-plugins)")
    return sd


@pytest.fixture
def null_sink():
    _pulse()
    name = f"ldtest{int(time.time() * 1000) % 100000}"
    r = subprocess.run(["pactl", "load-module", "module-null-sink", f"sink_name={name}"],
                       capture_output=True, text=True, check=True)
    module = r.stdout.strip()
    prev = subprocess.run(["pactl", "get-default-source"], capture_output=True, text=True)
    subprocess.run(["pactl", "set-default-source", f"{name}.monitor"], check=True)
    yield name
    if prev.returncode == 0 and prev.stdout.strip():
        subprocess.run(["pactl", "set-default-source", prev.stdout.strip()])
    subprocess.run(["pactl", "unload-module", module])


@pytest.fixture(scope="session")
def trained():
    """A model trained on synthetic songs whose music tells the figures, and held-out songs
    (``livedance.learn.synthetic``): ``(model, test_songs)``."""
    from livedance.learn.model import train_model
    from livedance.learn.synthetic import synthetic_songs

    songs = synthetic_songs(n_songs=5, n_figures=4, figures_per_song=12, seed=0)
    train = [s for s in songs if not s.perf.id.endswith("4")]
    test = [s for s in songs if s.perf.id.endswith("4")]
    return train_model(train), test


def run_in_display(script: str, args: list[str], env: dict, timeout: float = 120):
    """Run ``python -c script args…`` where it can open a window: on ``$DISPLAY`` if set,
    else on a private Xvfb server (skips if Xvfb is missing); returns the CompletedProcess.
    Skips when the display has no OpenGL."""
    import sys

    env = dict(env)
    xvfb = None
    if not env.get("DISPLAY"):
        if shutil.which("Xvfb") is None:
            pytest.skip("no DISPLAY and no Xvfb (apt-get install xvfb) for the window test")
        n = next(n for n in range(90, 190) if not Path(f"/tmp/.X11-unix/X{n}").exists()
                 and not Path(f"/tmp/.X{n}-lock").exists())
        xvfb = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "640x480x24", "-nolisten",
                                 "tcp"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        env["DISPLAY"] = f":{n}"
        for _ in range(50):
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                break
            time.sleep(0.1)
    try:
        res = subprocess.run([sys.executable, "-c", script, *args], env=env,
                             capture_output=True, text=True, timeout=timeout)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(10)
    if res.returncode != 0 and "cannot open an OpenGL window" in res.stderr:
        pytest.skip("no OpenGL-capable display: " + res.stderr.strip().splitlines()[-1])
    return res
