"""The live page in headless Chromium (Debian's chromium, driven by Playwright): it renders
the rose, puts the weather arrow, its wedge, the boat and the suggested heading at the right
bearings, and updates when a new estimate arrives."""

from __future__ import annotations

import asyncio
import math
import urllib.request

import pytest

from windward.live_page import LivePage
from windward.signalk import LiveError

from conftest import chromium_path


def view(t: float, weather: float, sigma: float, heading: float, status: str = "ok",
         others: list | None = None) -> dict:
    return {"time_s": t, "method": "kalman", "status": status, "heading_deg": heading,
            "weather_from_deg": weather, "sigma_deg": sigma, "suggested_heading_deg": weather,
            "force_n": 350.0, "others": others or []}


def at(deg: float, r: float) -> tuple[float, float]:
    return r * math.sin(math.radians(deg)), -r * math.cos(math.radians(deg))


async def _attr(page, selector: str, name: str) -> float:
    return float(await page.get_attribute(selector, name))


def test_page_renders_the_rose_and_follows_new_estimates(tmp_path):
    playwright = pytest.importorskip("playwright.async_api")

    async def main() -> None:
        srv = LivePage(port=0)
        await srv.start()
        try:
            for k in range(20):  # a history before the page opens
                srv.publish(view(float(k), 88.0 + 0.1 * k, 12.0, 80.0))
            srv.publish(view(20.0, 90.0, 10.0, 80.0))
            async with playwright.async_playwright() as p:
                browser = await p.chromium.launch(
                    executable_path=chromium_path(),
                    args=["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"])
                page = await browser.new_page(viewport={"width": 1100, "height": 800})
                await page.goto(srv.url)
                await page.wait_for_function(
                    "document.getElementById('weather').dataset.fromDeg === '90.0'")
                # the rose: 36 ticks, the four cardinal points where a compass has them
                assert await page.locator("#ticks line").count() == 36
                cards = page.locator("#ticks text.cardinal")
                assert await cards.all_text_contents() == ["N", "E", "S", "W"]
                east_x = await _attr(page, "#ticks text.cardinal:nth-of-type(2)", "x")
                assert east_x == pytest.approx(100.0, abs=0.2)
                # weather from 90 deg (east): the arrow starts at the east rim, points west
                x1, y1 = await _attr(page, "#weather", "x1"), await _attr(page, "#weather", "y1")
                x2 = await _attr(page, "#weather", "x2")
                assert (x1, y1) == pytest.approx(at(90.0, 126.0), abs=0.05) and x2 < x1
                # the +-1 sigma wedge spans 80..100 deg on the rim
                d = await page.get_attribute("#wedge", "d")
                assert d.startswith("M0,0 L")
                xs = [float(v) for v in d.replace("L", " ").replace("A", " ").split()[1].split(",")]
                assert xs == pytest.approx(at(80.0, 130.0), abs=0.05)
                assert "80" in await page.get_attribute("#boat", "transform")
                assert await page.text_content("#readout-weather") == "90\u00b0 \u00b1 10\u00b0"
                assert await page.text_content("#readout-suggested") == "90\u00b0"
                assert int(await page.get_attribute("#history-weather", "data-count")) == 21
                await page.screenshot(path=str(tmp_path / "before.png"))

                # a new estimate arrives: the picture follows
                srv.publish(view(21.0, 225.0, 5.0, 200.0, others=[
                    {"method": "baseline", "weather_from_deg": 231.0, "sigma_deg": 7.0,
                     "status": "ok"}]))
                await page.wait_for_function(
                    "document.getElementById('weather').dataset.fromDeg === '225.0'")
                x1, y1 = await _attr(page, "#weather", "x1"), await _attr(page, "#weather", "y1")
                assert (x1, y1) == pytest.approx(at(225.0, 126.0), abs=0.05)
                assert await page.get_attribute("#suggested", "data-heading-deg") == "225.0"
                assert await page.get_attribute("#boat", "data-heading-deg") == "200.0"
                assert int(await page.get_attribute("#history-weather", "data-count")) == 22
                assert "stale" not in (await page.get_attribute("#panel", "class") or "")
                assert await page.locator("#readout-others .other").all_text_contents() == [
                    "baseline 231\u00b0 \u00b1 7\u00b0 (ok)"]

                # stale inputs are shown as such, and the advice goes with a fresh `ok` only
                stale = view(22.0, 225.0, 5.0, 200.0, status="stale")
                stale["suggested_heading_deg"] = None
                srv.publish(stale)
                await page.wait_for_function(
                    "document.getElementById('panel').classList.contains('stale')")
                assert (await page.text_content("#readout-status")).startswith("stale")
                assert await page.get_attribute("#suggested", "visibility") == "hidden"
                assert await page.text_content("#readout-suggested") == "\u2013"
                await page.screenshot(path=str(tmp_path / "after.png"))
                await browser.close()
        finally:
            await srv.stop()

    asyncio.run(main())
    assert (tmp_path / "after.png").stat().st_size > 10_000


def test_page_server_answers_only_its_two_paths_and_stays_on_loopback():
    async def main() -> None:
        srv = LivePage(port=0)
        await srv.start()
        try:
            assert srv.url.startswith("http://127.0.0.1:")
            html = await asyncio.to_thread(
                lambda: urllib.request.urlopen(srv.url, timeout=5).read().decode())
            assert "<svg id=\"rose\"" in html and "__HISTORY_S__" not in html
            with pytest.raises(urllib.error.HTTPError) as e:
                await asyncio.to_thread(
                    lambda: urllib.request.urlopen(srv.url + "etc/passwd", timeout=5))
            assert e.value.code == 404
            e.value.close()
            taken = LivePage(port=srv.port)
            with pytest.raises(LiveError, match=f"page-port: {srv.port}"):
                await taken.start()
        finally:
            await srv.stop()

    asyncio.run(main())
