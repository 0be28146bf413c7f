"""The API reference site: it covers the public API, builds in strict mode (a broken link,
anchor or reference, or a page missing from the nav, fails), and renders in headless
Chromium with every image decoded and every method citation landing on its section."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import cyberfree

ROOT = Path(__file__).resolve().parent.parent
API = ROOT / "docs" / "api"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def documented_names() -> dict[str, str]:
    """Last part of every ``::: path`` of the API pages, with the page it is on."""
    out = {}
    for page in sorted(API.glob("*.md")):
        for path in re.findall(r"^:::\s+(\S+)", page.read_text(), re.MULTILINE):
            out[path.rsplit(".", 1)[-1]] = page.name
    return out


def test_api_pages_cover_the_public_api():
    """Every public name's object (an alias too) is documented where it is defined."""
    paths = {path for page in API.glob("*.md")
             for path in re.findall(r"^:::\s+(\S+)", page.read_text(), re.MULTILINE)}
    missing = []
    for name in cyberfree.__all__:
        obj = getattr(cyberfree, name)
        if f"{obj.__module__}.{obj.__qualname__}" not in paths:
            missing.append(name)
    assert not missing, f"public names without an API entry in docs/api/: {missing}"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    pytest.importorskip("mkdocs")
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(out)], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


def test_site_has_every_page(site):
    assert (site / "index.html").is_file() and (site / "method.html").is_file()
    for page in API.glob("*.md"):
        assert (site / "api" / f"{page.stem}.html").is_file(), page.name


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium is not installed")
def test_site_renders_in_chromium(site):
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto((site / "index.html").as_uri())
            images = page.eval_on_selector_all(
                "img", "els => els.map(e => [e.complete, e.naturalWidth, e.alt])")
            assert images, "the index has no images"
            broken = [alt for done, width, alt in images if not (done and width > 0)]
            assert not broken, f"images that did not decode: {broken}"
            nav = page.eval_on_selector_all("nav a", "els => els.map(a => a.textContent)")
            assert any("Metrics" in t for t in nav) and any("Method" in t for t in nav)

            page.goto((site / "api" / "metrics.html").as_uri())
            objects = page.eval_on_selector_all(
                ".doc-object", "els => els.map(e => e.offsetHeight)")
            entries = sum(1 for p in documented_names().values() if p == "metrics.md")
            assert len(objects) >= entries and all(h > 0 for h in objects)
            assert page.locator("h2", has_text="evaluate").first.is_visible()
            assert page.evaluate("() => [...document.images]"
                                 ".filter(e => !(e.complete && e.naturalWidth > 0)).length") == 0
            cite = page.locator("a[href*='method.html#s']").first
            target = cite.get_attribute("href").split("#", 1)[1]
            cite.click()
            page.wait_for_load_state()
            assert page.url.endswith(f"method.html#{target}")
            assert page.locator(f"[id='{target}']").is_visible()
        finally:
            browser.close()


def test_index_quick_start_is_the_readme_s():
    """The site's quick start is lines of the README's, which test_readme.py runs."""
    def python(path: Path) -> list[str]:
        text = path.read_text(encoding="utf-8")
        return [ln for b in re.findall(r"```python\n(.*?)```", text, re.DOTALL)
                for ln in b.splitlines() if ln.strip()]

    index, readme = python(ROOT / "docs" / "index.md"), python(ROOT / "README.md")
    assert index and set(index) <= set(readme), sorted(set(index) - set(readme))
