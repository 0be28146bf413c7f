"""The quick reproduction's report in a real headless browser: images decode, tables render."""

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = Path(os.environ.get("CYBERFREE_ARTIFACTS", Path(__file__).parent.parent
                                / "test-artifacts"))


@pytest.fixture(scope="module")
def quick_report(quick_reproduction):
    return quick_reproduction.report


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium is not installed")
def test_report_renders_in_chromium(quick_report):
    sync_api = pytest.importorskip("playwright.sync_api")
    args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=args)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto(quick_report.as_uri())
            images = page.eval_on_selector_all(
                "img", "els => els.map(e => [e.complete, e.naturalWidth, e.alt])")
            assert images, "the report has no images"
            broken = [alt for done, width, alt in images if not (done and width > 0)]
            assert not broken, f"images that did not decode: {broken}"
            tables = page.eval_on_selector_all(
                "table", "els => els.map(t => [t.rows.length, t.offsetHeight])")
            assert tables and all(rows >= 2 and height > 0 for rows, height in tables)
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=True)
        finally:
            browser.close()
