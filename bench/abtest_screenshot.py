"""A screenshot of a kit's pair page in headless Chromium (for docs/abtest.md).

    python bench/abtest_screenshot.py KIT OUT.png [--at 4.0]

Serves the kit on a free localhost port, starts a throw-away participant (its answers file
is restored afterwards), presses Play, waits ``--at`` seconds of playback, picks a rating and
saves the page.  Needs Debian's chromium and chromium-driver and pip's selenium.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from livedance.abtest.manifest import ANSWERS  # noqa: E402
from livedance.abtest.server import make_server  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("kit")
    ap.add_argument("out")
    ap.add_argument("--at", type=float, default=4.0, help="seconds of playback (4)")
    args = ap.parse_args()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    answers = Path(args.kit) / ANSWERS
    saved = answers.read_bytes() if answers.exists() else None
    srv = make_server(args.kit, port=0)
    threading.Thread(target=srv.serve_forever, args=(0.05,), daemon=True).start()
    prof = tempfile.mkdtemp()
    o = webdriver.ChromeOptions()
    for f in ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage",
              f"--user-data-dir={prof}", "--window-size=1360,860", "--mute-audio",
              "--autoplay-policy=no-user-gesture-required"]:
        o.add_argument(f)
    o.binary_location = shutil.which("chromium")
    drv = webdriver.Chrome(options=o, service=Service(shutil.which("chromedriver")))
    try:
        wait = WebDriverWait(drv, 20)
        drv.get(f"http://127.0.0.1:{srv.server_address[1]}/")
        drv.find_element(By.ID, "consent").click()
        drv.find_element(By.ID, "start").click()
        wait.until(lambda x: x.find_element(By.ID, "mycode").text)
        drv.find_element(By.ID, "begin").click()
        drv.find_element(By.ID, "play").click()
        wait.until(lambda x: x.execute_script(
            "return document.getElementById('va').currentTime > arguments[0]", args.at))
        drv.execute_script("document.getElementById('va').pause();"
                           "document.getElementById('vb').pause()")
        drv.find_element(By.CSS_SELECTOR, "input[name=r][value='1']").click()
        time.sleep(0.3)
        drv.save_screenshot(args.out)
        print(f"{args.out}: pair page at {args.at:g} s of playback")
    finally:
        drv.quit()
        srv.shutdown()
        srv.server_close()
        shutil.rmtree(prof, ignore_errors=True)
        if saved is None:
            answers.unlink(missing_ok=True)
        else:
            answers.write_bytes(saved)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
