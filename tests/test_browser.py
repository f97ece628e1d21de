"""The report in a real browser: headless Chromium loads the HTML page of a quick
reproduction, which must show no console error and no broken image, sort and filter its
event browser, open an event's charts and animation, and look like a page (screenshot).

Chromium and its driver come from Debian (``apt-get install chromium chromium-driver``;
``.ci/run`` installs them and sets ``PRCONTACT_REQUIRE_BROWSER=1`` so that a missing
browser fails there). ``PRCONTACT_REPORT_DIR=results/report`` tests a report already
written (for example by ``make reproduce``) instead, and ``PRCONTACT_SCREENSHOT=FILE``
keeps a copy of the screenshot.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

# the report of the quick reproduction: with its other readers, in one test process
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("quick_results")]

INSTALL = (
    "the browser test needs Chromium and its WebDriver: apt-get install chromium "
    "chromium-driver (Debian), and pip install selenium (in the dev extra)"
)
WIDTH, HEIGHT = 1400, 1800


def _executables() -> tuple[str, str] | None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    return (browser, driver) if browser and driver else None


@pytest.fixture(scope="module")
def browser():
    found = _executables()
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        found = None
    if found is None:
        if os.environ.get("PRCONTACT_REQUIRE_BROWSER") == "1":
            pytest.fail(INSTALL)
        pytest.skip(INSTALL)
    options = webdriver.ChromeOptions()
    options.binary_location = found[0]
    for argument in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--window-size={WIDTH},{HEIGHT}",
    ):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(found[1]), options=options)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def report_dir(request) -> Path:
    if os.environ.get("PRCONTACT_REPORT_DIR"):
        return Path(os.environ["PRCONTACT_REPORT_DIR"]).resolve()
    return request.getfixturevalue("quick_results") / "report"


@pytest.fixture(scope="module")
def page(browser, report_dir):
    browser.get((report_dir / "report.html").as_uri())
    return browser


def _visible_ids(driver) -> list[int]:
    return driver.execute_script(
        "return [...document.querySelectorAll('#eb-table tbody tr')].map(r => +r.dataset.id)"
    )


def _column(driver, key: str) -> list[str]:
    return driver.execute_script(
        "const i = [...document.querySelectorAll('#eb-table th')]"
        f".findIndex(th => th.dataset.key === '{key}');"
        "return [...document.querySelectorAll('#eb-table tbody tr')]"
        ".map(r => r.cells[i].textContent)"
    )


def test_the_page_loads_without_errors_or_broken_images(page):
    errors = [entry for entry in page.get_log("browser") if entry["level"] == "SEVERE"]
    assert errors == []
    images = page.execute_script(
        "return [...document.images].map(i => [i.complete, i.naturalWidth])"
    )
    assert len(images) >= 10
    assert all(complete and width > 0 for complete, width in images)


def test_the_event_table_filters_and_sorts(page, report_dir):
    from selenium.webdriver.common.by import By

    events = pd.read_csv(report_dir / "events.csv")
    count = page.find_element(By.ID, "eb-count")
    assert count.text == f"{len(events)} of {len(events)} events"
    assert sorted(_visible_ids(page)) == sorted(events["id"])
    # a word of the filter: the events whose case has it
    case = events["case"].value_counts().index[-1]
    box = page.find_element(By.ID, "eb-filter")
    box.send_keys(case)
    wanted = events.loc[events["case"].str.contains(case), "id"]
    assert sorted(_visible_ids(page)) == sorted(wanted)
    assert count.text == f"{len(wanted)} of {len(events)} events"
    box.clear()
    box.send_keys("no event has this")
    assert _visible_ids(page) == []
    box.clear()
    box.send_keys(" ")  # clear() fires no input event
    assert len(_visible_ids(page)) == len(events)
    # two clicks on a numeric column: ascending, then descending
    header = page.find_element(By.CSS_SELECTOR, "#eb-table th[data-key='peak_force']")
    header.click()
    ascending = [float(v) for v in _column(page, "peak_force") if v]
    assert ascending == sorted(ascending) and len(ascending) > 1
    header.click()
    assert header.get_attribute("aria-sort") == "descending"
    assert float(_column(page, "peak_force")[0]) == events["peak_force"].max()


def test_an_event_opens_its_charts_and_animation(page, report_dir):
    from selenium.webdriver.common.by import By

    events = pd.read_csv(report_dir / "events.csv")
    chosen = int(events.loc[events["peak_force"].idxmax(), "id"])
    row = page.find_element(By.CSS_SELECTOR, f"#eb-table tbody tr[data-id='{chosen}']")
    page.execute_script("arguments[0].scrollIntoView({block: 'center'})", row)
    row.click()
    detail = page.find_element(By.ID, "eb-detail")
    assert detail.is_displayed()
    assert detail.find_element(By.TAG_NAME, "h3").text.startswith(f"event {chosen}:")
    assert len(detail.find_elements(By.CSS_SELECTOR, "svg path")) >= 3  # force traces
    branches = detail.find_elements(By.CSS_SELECTOR, "table tr")
    assert len(branches) > 1  # a header and the reactions from the decision instant
    label = "const c = document.querySelector('#eb-detail canvas');"
    inked = page.execute_script(
        label + "const p = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        "let n = 0; for (let i = 3; i < p.length; i += 4) if (p[i] > 0) n++; return n;"
    )
    assert inked > 500  # the robot is drawn
    slider = detail.find_element(By.CSS_SELECTOR, "input[type=range]")
    detail.find_element(By.TAG_NAME, "button").click()  # play
    before = int(slider.get_attribute("value"))
    page.execute_script("return new Promise(done => setTimeout(done, 400))")
    assert int(slider.get_attribute("value")) != before  # the animation runs


def test_a_screenshot_of_the_report_is_not_blank(page, report_dir, tmp_path):
    from selenium.webdriver.common.by import By

    events = pd.read_csv(report_dir / "events.csv")
    clamping = int(events.loc[events["case"].str.startswith("clamping"), "id"].iloc[0])
    page.execute_script(f"document.querySelector(\"#eb-table tr[data-id='{clamping}']\").click()")
    detail = page.find_element(By.ID, "eb-detail")
    page.execute_script("arguments[0].scrollIntoView()", page.find_element(By.ID, "event-browser"))
    path = tmp_path / "report.png"
    assert page.save_screenshot(str(path))
    image = Image.open(io.BytesIO(path.read_bytes())).convert("L")
    assert WIDTH - 20 <= image.size[0] <= WIDTH and HEIGHT - 200 <= image.size[1] <= HEIGHT
    pixels = np.asarray(image, dtype=float)
    assert pixels.std() > 20  # text, tables and charts, not one colour
    assert (pixels < 128).mean() > 0.01  # some dark ink
    assert detail.is_displayed()
    if os.environ.get("PRCONTACT_SCREENSHOT"):
        shutil.copy(path, Path(os.environ["PRCONTACT_SCREENSHOT"]))
