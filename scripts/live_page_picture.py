"""Draws docs/live-page.png: the live page with the Kalman estimates of a simulated quarter
turn, in headless Chromium (Playwright).  python scripts/live_page_picture.py [OUT]"""

from __future__ import annotations

import asyncio
import math
import shutil
import sys

import numpy as np

import windward as ww
from windward.live_page import LivePage


async def main(out: str) -> None:
    log = ww.simulate("thesis-quarter-turn")
    res = ww.estimate(log.without_truth(), "thesis-30ft", methods=["kalman"])["kalman"]
    t = log["time_s"].to_numpy()
    heading = log["heading_deg"].to_numpy()
    srv = LivePage(port=0)
    await srv.start()
    for k in range(0, len(t), 5):
        w, s = res.weather_from_deg[k], res.sigma_deg[k]
        srv.publish({"time_s": float(t[k]), "method": "kalman",
                     "status": str(res.status[k]),
                     "heading_deg": float(heading[k]) if math.isfinite(heading[k]) else None,
                     "weather_from_deg": float(w) if np.isfinite(w) else None,
                     "sigma_deg": float(s) if np.isfinite(s) else None,
                     "suggested_heading_deg": float(w) if np.isfinite(w) else None,
                     "force_n": float(res.force_n[k]) if np.isfinite(res.force_n[k]) else None})
    from playwright.async_api import async_playwright

    async with async_playwright() as p:
        browser = await p.chromium.launch(
            executable_path=shutil.which("chromium"),
            args=["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"])
        page = await browser.new_page(viewport={"width": 1100, "height": 720})
        await page.goto(srv.url)
        await page.wait_for_function("document.getElementById('weather').dataset.fromDeg")
        await page.screenshot(path=out)
        await browser.close()
    await srv.stop()


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1] if len(sys.argv) > 1 else "docs/live-page.png"))
