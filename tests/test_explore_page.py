"""The explorer page in headless Chromium: a click on a front point shows its details."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from cyberfree import paper_scenario
from cyberfree.explore import explore
from cyberfree.stages.sensors import default_reference

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

POINT_JS = """name => {
    const doc = Bokeh.documents[0];
    const plot = doc.get_model_by_name('explorer-plot');
    const src = doc.get_model_by_name(name).data_source;
    const view = [...Bokeh.index].find(v => v.model === plot) ||
                 Bokeh.index.get_one(plot);
    const sx = view.frame.x_scale.compute(src.data.x[0]);
    const sy = view.frame.y_scale.compute(src.data.y[0]);
    const box = view.canvas_view.el.getBoundingClientRect();
    return [box.left + sx, box.top + sy, src.data.label[0]];
}"""


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    scn = paper_scenario().with_changes(montecarlo={"n_eval": 200, "n_projection": 30})
    out = tmp_path_factory.mktemp("page") / "store"
    explore(scn, out, sensors="1/2,1/5,2/3", actuators="1,4", workers=1,
            reference=default_reference(paper_scenario()))
    return out / "explorer.html"


def test_page_is_self_contained(page):
    text = page.read_text()
    assert "https://" not in text.split("<body")[0].replace("https://bokeh.org", "")
    assert "cdn.bokeh.org" not in text


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium is not installed")
@pytest.mark.parametrize("renderer, words", [("front", ["on the front", "gates", "<svg"]),
                                             ("designs", ["export", "cyberfree export"])])
def test_click_a_point_shows_its_details(page, renderer, words):
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            tab = browser.new_page(viewport={"width": 1300, "height": 900})
            errors = []
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.goto(page.as_uri())
            tab.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                  "[...Bokeh.index].length > 0")
            x, y, label = tab.evaluate(POINT_JS, renderer)
            tab.mouse.click(x, y)
            shown = tab.locator("h3.design-label")  # CSS locators pierce Bokeh's shadow DOM
            shown.wait_for(timeout=10000)
            assert shown.inner_text() == label
            details = shown.locator("xpath=..").inner_html()
            for w in words:
                assert w in details, w
            assert not errors
        finally:
            browser.close()
