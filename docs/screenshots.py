"""Screenshots of an explorer page in headless Chromium (the README's docs/images/explorer-*.png).

    gphdm demo --out demo
    gphdm explore demo/model.pt --out explore.html
    python docs/screenshots.py explore.html docs/images          # needs chromium, chromedriver, selenium

Writes explorer-hover.png (the pointer over the latent disk, the decoded hand beside it) and
explorer-motion.png (the first pair's first method playing). Exits 1 if the page logs a console error.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--window-size=1060,900")


def main(page: str, folder: str, hover=(70, -40)) -> int:
    opts = Options()
    opts.binary_location = "/usr/bin/chromium"
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    try:
        t = time.perf_counter()
        driver.get(Path(page).resolve().as_uri())
        print(f"page loaded in {time.perf_counter() - t:.2f} s")
        canvas = driver.find_element(By.ID, "panel-0")
        ActionChains(driver).move_to_element_with_offset(canvas, *hover).perform()
        driver.save_screenshot(str(out / "explorer-hover.png"))
        ActionChains(driver).move_to_element(driver.find_element(By.ID, "title")).perform()
        driver.find_element(By.ID, "play").click()
        time.sleep(1.5)
        driver.find_element(By.ID, "play").click()  # pause on the frame reached
        driver.save_screenshot(str(out / "explorer-motion.png"))
        errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
    finally:
        driver.quit()
    for e in errors:
        print("console error:", e.get("message"))
    print(f"wrote {out / 'explorer-hover.png'} and {out / 'explorer-motion.png'}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
