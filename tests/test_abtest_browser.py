"""abtest end to end: ``make`` on a song with the shipped model, ``serve``, a real headless
Chromium driven by Selenium (consent, play — the videos must advance —, rate, reload, resume
by code, finish), then the JSONL and ``report`` must show exactly the answers given."""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from livedance.abtest.conditions import table_from_data
from livedance.abtest.make import make_kit
from livedance.abtest.manifest import read_key, read_manifest
from livedance.abtest.report import analyse
from livedance.abtest.server import make_server, read_answers

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def click_song(path, seconds=20.0, bpm=120.0, sr=22050, seed=0):
    """A song with a clear pulse: accented downbeats every 4 beats, notes changing per bar."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sr)) / sr
    y = 0.15 * np.sin(2 * np.pi * 110 * t)
    notes = [220.0, 261.6, 329.6, 392.0]
    n = int(0.12 * sr)
    env = np.exp(-np.arange(n) / (0.02 * sr))
    for k, tb in enumerate(np.arange(0.5, seconds - 0.2, 60.0 / bpm)):
        i = int(tb * sr)
        f = notes[(k // 4) % 4] * (2 if k % 4 == 0 else 1)
        s = (1.0 if k % 4 == 0 else 0.5) * env * (np.sin(2 * np.pi * f * np.arange(n) / sr)
                                                  + 0.3 * rng.standard_normal(n))
        y[i:i + n] += s[: len(y) - i]
    sf.write(path, (0.5 * y / np.abs(y).max()).astype(np.float32), sr)


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    """A real kit: 2 segments of ~2 s, best (MLPG) vs only-transition (thesis sampler)."""
    if not (ROOT / "models" / "default.ldm").exists():
        pytest.skip("models/default.ldm is not in this checkout")
    d = tmp_path_factory.mktemp("abtest")
    click_song(d / "click.wav")
    table = table_from_data({"conditions": {
        "best": {"choreography": "best"},
        "transition": {"choreography": "transition", "method": "thesis"}},
        "pairs": [{"a": "best", "b": "transition", "segments": 2}]})
    res = make_kit([str(d / "click.wav")], d / "kit", table, seconds=2.0, seed=3,
                   size=(192, 108), fps=15, style="C", jobs=2, progress=False)
    return d / "kit", res


def test_make_writes_browser_playable_clips_that_differ_only_in_the_dance(kit):
    import av

    d, res = kit
    assert res["segments"] == 2 and res["trials"] == 4
    key, man = read_key(d), read_manifest(d)
    text = (d / "manifest.json").read_text()
    assert "best" not in text and "transition" not in text and "thesis" not in text
    infos = []
    for seg in key["segments"]:
        assert seg["end_s"] - seg["start_s"] == pytest.approx(2.0, abs=0.05)  # one bar
        pair = []
        for side in ("a", "b"):
            with av.open(str(d / "clips" / seg[side]["clip"])) as c:
                v, a = c.streams.video[0], c.streams.audio[0]
                n = sum(1 for _ in c.decode(v))
                pair.append((v.codec_context.name, v.codec_context.width,
                             v.codec_context.height, a.codec_context.name, n))
        assert pair[0] == pair[1]  # same codec, size, frame count on both sides
        infos += pair
        a_bytes = (d / "clips" / seg["a"]["clip"]).read_bytes()
        assert a_bytes != (d / "clips" / seg["b"]["clip"]).read_bytes()
    assert all(i[:4] == ("h264", 192, 108, "aac") for i in infos)
    assert all(i[4] == 30 for i in infos)  # 2 s at 15 fps
    assert len(man["trials"]) == 4


def _driver(tmp):
    from selenium import webdriver  # heavy and optional: only for the browser test
    from selenium.webdriver.chrome.service import Service

    o = webdriver.ChromeOptions()
    for f in ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage",
              f"--user-data-dir={tmp}", "--window-size=1400,900",
              "--autoplay-policy=no-user-gesture-required", "--mute-audio"]:
        o.add_argument(f)
    o.binary_location = CHROMIUM
    return webdriver.Chrome(options=o, service=Service(CHROMEDRIVER))


def test_a_participant_in_chromium_consents_plays_rates_reloads_resumes_and_finishes(
        kit, tmp_path):
    if not CHROMIUM or not CHROMEDRIVER:
        pytest.skip("chromium and chromium-driver are not installed (apt-get install chromium "
                    "chromium-driver)")
    pytest.importorskip("selenium", reason="pip install selenium (the test extras)")
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    d, _ = kit
    srv = make_server(d, port=0)
    th = threading.Thread(target=srv.serve_forever, args=(0.05,), daemon=True)
    th.start()
    url = f"http://127.0.0.1:{srv.server_address[1]}/"
    drv = _driver(tmp_path / "profile")
    given = []
    try:
        wait = WebDriverWait(drv, 20, poll_frequency=0.1)
        drv.get(url)
        assert drv.find_element(By.ID, "start").get_attribute("disabled")  # consent first
        drv.find_element(By.ID, "consent").click()
        drv.find_element(By.ID, "start").click()
        wait.until(lambda x: x.find_element(By.ID, "mycode").text)
        code = drv.find_element(By.ID, "mycode").text
        drv.find_element(By.ID, "begin").click()

        def rate_current(rating):
            wait.until(lambda x: x.find_element(By.ID, "trial").is_displayed())
            tid = drv.execute_script("return state.trial.id")
            drv.find_element(By.ID, "play").click()
            # both videos really play, in sync
            wait.until(lambda x: x.execute_script(
                "return document.getElementById('va').currentTime > 0.3 && "
                "document.getElementById('vb').currentTime > 0.3"))
            ta, tb = drv.execute_script("return [document.getElementById('va').currentTime, "
                                        "document.getElementById('vb').currentTime]")
            assert abs(ta - tb) < 0.5
            ended, disabled = drv.execute_script(
                "return [document.getElementById('va').ended, "
                "document.getElementById('next').disabled]")
            assert ended or disabled  # no answer before the pair has been watched
            drv.find_element(By.CSS_SELECTOR, f"input[name=r][value='{rating}']").click()
            wait.until(lambda x: x.find_element(By.ID, "next").is_enabled())  # after 'ended'
            drv.find_element(By.ID, "next").click()
            wait.until(lambda x: x.execute_script(
                "return state.finished || state.trial.id !== arguments[0]", tid))
            given.append((tid, rating))

        rate_current(2)
        drv.refresh()  # a closed tab or a reload: back to the welcome page
        wait.until(lambda x: x.find_element(By.ID, "welcome").is_displayed())
        drv.find_element(By.ID, "code").send_keys(code.lower())
        drv.find_element(By.ID, "resume").click()
        wait.until(lambda x: "Pair 2 of 4" in x.find_element(By.ID, "progress-text").text)
        for r in (-1, 0, -2):
            rate_current(r)
        wait.until(lambda x: x.find_element(By.ID, "done").is_displayed())
    finally:
        drv.quit()
        srv.shutdown()
        srv.server_close()
    recs, cut = read_answers(d / "answers.jsonl")
    assert cut == 0
    assert [(r["trial"], r["rating"]) for r in recs if r["type"] == "answer"] == given
    assert {r["participant"] for r in recs} == {code}
    assert all(r["plays"] >= 1 for r in recs if r["type"] == "answer")
    # the report shows the same answers: preferences for 'transition' over 'best'
    key = read_key(d)
    left = {t.id: t.left for t in key["layout_obj"].trials}
    prefs = [r if left[t] == "a" else -r for t, r in given]
    rep = analyse(d, n_boot=200)
    assert rep["answers"] == 4 and rep["participants"] == 1
    assert rep["cells"][0]["mean"] == pytest.approx(np.mean(prefs))
    assert rep["consistency"][0]["answers"] == 4 and rep["consistency"][0]["both_orders"] == 2
    assert json.loads(json.dumps(rep))["cells"][0]["answers"] == 4
