"""The report in a real browser: headless Chromium loads it from file:// and we check there are
no console errors, the table and every image render, and the 3D canvas draws something.

Needs the Debian packages ``chromium`` and ``chromium-driver`` (``make test`` installs them
when it can) and ``selenium`` (the dev extra); skips with the reason otherwise. Screenshots are
saved in the test's tmp dir (the path is printed; ``pytest -s`` shows it)."""

from __future__ import annotations

import io
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from report_folders import make_benchmark_folder, make_handover_folder

from contacthandover.report.html import build_report

CHROMIUM = next((p for p in ("/usr/bin/chromium", shutil.which("chromium")) if p), None)
DRIVER = next((p for p in ("/usr/bin/chromedriver", shutil.which("chromedriver")) if p), None)
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--enable-unsafe-swiftshader",  # software WebGL (swiftshader) without a GPU
    "--hide-scrollbars",
    "--window-size=1400,1000",
)


def _missing() -> str | None:
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[dev]')"
    for path, what in ((CHROMIUM, "chromium"), (DRIVER, "chromedriver")):
        if not path or not Path(path).is_file():
            return (
                f"{what} not found: apt-get install -y chromium chromium-driver (make test tries)"
            )
    return None


pytestmark = pytest.mark.skipif(_missing() is not None, reason=str(_missing()))


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="ch-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    try:
        driver = webdriver.Chrome(options=options, service=Service(DRIVER))
    except WebDriverException as exc:
        pytest.skip(f"headless Chromium did not start: {str(exc).splitlines()[0]}")
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _load(driver, index: Path) -> list[dict]:
    driver.get_log("browser")  # drop what earlier pages logged
    driver.get(index.resolve().as_uri())
    deadline = time.time() + 20
    while time.time() < deadline:
        if driver.execute_script("return document.readyState") == "complete":
            break
        time.sleep(0.1)
    # bring every (lazy) image into view and wait until they are decoded
    for img in driver.find_elements("css selector", "img"):
        driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", img)
    deadline = time.time() + 20
    while time.time() < deadline and not driver.execute_script(
        "return Array.from(document.images).every(i => i.complete)"
    ):
        time.sleep(0.1)
    driver.execute_script("window.scrollTo(0, 0)")
    return driver.get_log("browser")


def _errors(logs: list[dict]) -> list[str]:
    return [e["message"] for e in logs if e.get("level") == "SEVERE"]


def _check_images(driver) -> int:
    images = driver.execute_script(
        "return Array.from(document.images).map(i => [i.getAttribute('src'), i.naturalWidth])"
    )
    assert images, "no images on the page"
    broken = [src for src, width in images if not width]
    assert not broken, f"images that did not render: {broken}"
    return len(images)


def _canvas_pixels(driver, tmp_path: Path, name: str) -> np.ndarray:
    """The first 3D canvas as seen on screen (a cropped screenshot), RGB uint8."""
    from PIL import Image

    canvas = driver.find_element("css selector", ".ch-viewer canvas")
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", canvas)
    time.sleep(0.3)
    shot = canvas.screenshot_as_png
    (tmp_path / f"{name}_canvas.png").write_bytes(shot)
    return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"))


def _full_screenshot(driver, path: Path) -> Path:
    height = driver.execute_script("return document.body.scrollHeight")
    driver.set_window_size(1400, min(int(height) + 40, 8000))
    driver.execute_script("window.scrollTo(0, 0)")
    time.sleep(0.5)
    driver.save_screenshot(str(path))
    driver.set_window_size(1400, 1000)
    print(f"screenshot: {path}")
    return path


def test_handover_report_in_chromium(browser, tmp_path):
    run = make_handover_folder(tmp_path / "mug")
    index = build_report(run)
    logs = _load(browser, index)
    assert not _errors(logs), _errors(logs)
    table = browser.find_element("css selector", "table.results")
    assert table.is_displayed() and table.size["height"] > 60
    rows = table.find_elements("css selector", "tr")
    assert len(rows) == 3  # header, ours, a4
    assert "82.0" in rows[1].text and "71.7" in rows[1].text
    # contacts.png, ours' third-person / eye / eye-contacts / grasp, a4's (same) grasp
    assert _check_images(browser) == 6
    # the viewer mounted, WebGL drew the scene: read back the canvas, then look at the screen
    assert browser.execute_script("return (window.CH_VIEWERS || []).length") == 1
    drawn = browser.execute_script("return window.CH_VIEWERS[0].drawnFraction()")
    assert drawn > 0.05, f"only {drawn:.3f} of the canvas differs from the background"
    pixels = _canvas_pixels(browser, tmp_path, "handover")
    assert pixels.shape[0] > 200 and pixels.shape[1] > 300
    assert pixels.reshape(-1, 3).std(axis=0).max() > 15, "the 3D canvas looks blank"
    _full_screenshot(browser, tmp_path / "handover_report.png")
    # layer toggles: hiding every layer leaves only the floor grid
    browser.execute_script(
        "window.CH_VIEWERS[0].layers.forEach(l => l.visible = false); window.CH_VIEWERS[0].draw()"
    )
    assert browser.execute_script("return window.CH_VIEWERS[0].drawnFraction()") < drawn / 3
    assert not _errors(browser.get_log("browser"))


def test_benchmark_report_in_chromium(browser, tmp_path):
    run = tmp_path / "bench"
    make_benchmark_folder(run, objects=("mug", "ycb:hammer"), seeds=(0,))
    index = build_report(run)
    logs = _load(browser, index)
    assert not _errors(logs), _errors(logs)
    table = browser.find_element("css selector", "table.results")
    assert [r.text.split()[0] for r in table.find_elements("css selector", "tr")[1:]] == [
        "ours",
        "a1",
        "a4",
    ]
    assert "vs predicted cluster" in table.text
    assert "No ground truth for ycb:hammer" in browser.find_element("css selector", ".warning").text
    _check_images(browser)
    pixels = _canvas_pixels(browser, tmp_path, "benchmark")
    assert pixels.reshape(-1, 3).std(axis=0).max() > 15, "the 3D canvas looks blank"
    _full_screenshot(browser, tmp_path / "benchmark_report.png")


def test_viewer_reports_missing_scene_data_on_the_page(browser, tmp_path):
    run = make_handover_folder(tmp_path / "mug")
    index = build_report(run)
    (run / "report" / "scenes" / "mug_s0_ours.js").write_text("// emptied\n")
    _load(browser, index)
    text = browser.find_element("css selector", ".ch-viewer").text
    assert "3D scene data missing" in text
