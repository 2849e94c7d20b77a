"""The documentation site builds with warnings as errors, and a real browser shows it cleanly.

The site is built once (a module fixture) into a temporary folder, exactly as CI and the README
build it (``sphinx-build -W --keep-going -b html docs OUT``); nothing is written under
``docs/``. Headless Chromium then opens the pages as file:// URLs: no console errors, the
expected titles, the architecture picture drawn, MathJax served from the build folder, every
page of the user guide (docs/guide/) built and linked from the index. Skipped without the
``docs`` extra (sphinx, numpydoc, myst-nb, sphinx-mathjax-offline, furo), and the browser
tests without Chromium, chromedriver or selenium. Everything that needs the built site is marked
slow (the build takes ~20 s on the project's 2-core machine).
"""

from __future__ import annotations

import json
import pkgutil
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from chromium import CHROMEDRIVER, CHROMIUM, start_chromium
from printed import assert_prints

for _name in ("sphinx", "numpydoc", "myst_nb", "sphinx-mathjax-offline", "furo"):
    pytest.importorskip(_name, reason=f"{_name} is not installed (pip install -e '.[docs]')")

import coopreach  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
GUIDE_PAGES = sorted(p.stem for p in (DOCS / "guide").glob("*.rst"))
SCREENSHOTS = {"index": Path("/tmp/docs_index.png"),
               "adding_a_term": Path("/tmp/docs_adding_a_term.png"),
               "guide": Path("/tmp/docs_guide_results.png")}
WINDOW = (1280, 1000)
BUILD_TIMEOUT_S = 300
"""The build takes 17-20 s on the project's 2-core machine; 300 s only stops a hung build."""
BRIEF_PACKAGES = ("coopreach.visualization.", "coopreach.sweep.")
"""The optional parts are documented in brief, by their package page (docs/api/optional.rst)."""


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The built site (the HTML folder), built with ``-W --keep-going``."""
    out = tmp_path_factory.mktemp("docs-html")
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(out / ".doctrees"), str(DOCS), str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    assert proc.returncode == 0, f"sphinx-build failed:\n{proc.stdout}\n{proc.stderr}"
    print(f"docs built in {time.monotonic() - start:.1f} s")
    return out


def _text(html_file: Path) -> str:
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html_file.read_text()))


# ---- the build -----------------------------------------------------------------------------
def test_every_public_module_has_a_page() -> None:
    documented = {m for page in DOCS.rglob("*.rst")
                  for m in re.findall(r"^\.\. automodule:: (\S+)", page.read_text(), re.M)}
    public = {m.name for m in pkgutil.walk_packages(coopreach.__path__, "coopreach.")
              if not any(part.startswith("_") for part in m.name.split("."))
              and not m.name.startswith(BRIEF_PACKAGES)}
    assert public | {"coopreach"} <= documented, sorted(public - documented)


def test_api_pages_follow_the_layout() -> None:
    """``docs/api/`` is what ``docs/api_pages.py`` writes from the package's layout (a page per
    module and per package): a moved or new module that was not written up fails here."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("api_pages", DOCS / "api_pages.py")
    api_pages = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(api_pages)
    want = api_pages.pages()
    stale = sorted(rel for rel, text in want.items()
                   if not (DOCS / "api" / rel).exists()
                   or (DOCS / "api" / rel).read_text() != text)
    extra = sorted(p.relative_to(DOCS / "api").as_posix() for p in (DOCS / "api").rglob("*.rst")
                   if p.relative_to(DOCS / "api").as_posix() not in want
                   and p.name not in api_pages.HAND_WRITTEN)
    assert (stale, extra) == ([], []), "run python docs/api_pages.py"


@pytest.mark.slow
def test_site_builds_and_links_the_api(site: Path) -> None:
    for page in ("index", "architecture", "adding_a_term", "notebooks", "api/index",
                 "api/coopreach", "api/terms/base", "api/closed_loop", "api/sim/compiled"):
        assert (site / f"{page}.html").is_file(), page
    base = (site / "api" / "terms" / "base.html").read_text()
    assert 'id="coopreach.terms.base.Term"' in base
    # a re-exported name in a docstring links to where the object is documented (conf.py)
    assert 'href="../closed_loop.html#coopreach.closed_loop.ClosedLoop"' in base


@pytest.mark.slow
def test_every_guide_page_is_built_and_linked_from_the_index(site: Path) -> None:
    index = (site / "index.html").read_text()
    for page in GUIDE_PAGES:
        assert (site / "guide" / f"{page}.html").is_file(), page
        assert f'href="guide/{page}.html"' in index, f"index.html does not link guide/{page}"
    # the performance page's tables are drawn from benchmarks/ (docs/_ext/guide_tables.py)
    assert "benchmarks/results-2026-12-16-late.json" in _text(site / "guide" / "performance.html")


@pytest.mark.slow
def test_site_loads_nothing_from_the_network(site: Path) -> None:
    remote = re.compile(r"""<(?:script|link|img)\b[^>]*\b(?:src|href)=["'](?:https?:)?//""")
    offenders = [str(p.relative_to(site)) for p in site.rglob("*.html")
                 if remote.search(p.read_text())]
    assert not offenders, offenders
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()


@pytest.mark.slow
def test_tutorial_shows_the_example_whole(site: Path) -> None:
    text = _text(site / "adding_a_term.html")
    for line in (ROOT / "examples" / "custom_coupling.py").read_text().splitlines():
        if line.strip().startswith(("class ", "def ")):
            assert line.strip().split("(")[0] in text, line


@pytest.mark.slow
def test_tutorial_output_is_what_the_example_prints() -> None:
    page = (DOCS / "adding_a_term.rst").read_text()
    block = re.search(r":name: custom-coupling-output\n\n(.*?)\n\n", page, re.S)
    assert block, "the tutorial must hold the example's output"
    expected = "\n".join(line[3:] for line in block.group(1).splitlines())
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "custom_coupling.py")],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert_prints(proc.stdout, expected)


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebooks_rendered_as_committed(site: Path, path: Path) -> None:
    built = site / "notebooks" / f"{path.stem}.html"
    assert built.is_file()
    nb = json.loads(path.read_text())
    html = built.read_text()
    text = _text(built)
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert html.count('class="cell docutils container"') == len(code)
    # outputs only where the committed notebook has them: nothing was executed
    with_outputs = [c for c in code if c.get("outputs")]
    assert html.count('class="cell_output docutils container"') == len(with_outputs)
    title = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    heading = "".join(title["source"]).splitlines()[0].lstrip("# ").strip()
    assert heading.split(":")[0] in text


# ---- in a browser --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        pytest.skip(f"no Chromium at {CHROMIUM} or no chromedriver at {CHROMEDRIVER}")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    driver = start_chromium(webdriver, tmp_path_factory.mktemp("chromium-profile"), WINDOW,
                            console_log=True)
    yield driver
    driver.quit()


def open_page(driver, page: Path, timeout: float = 15.0) -> list[dict]:
    """Open ``page``, wait until it has loaded; return the console's SEVERE entries."""
    driver.get_log("browser")  # drop what an earlier page logged
    driver.get(page.as_uri())
    deadline = time.monotonic() + timeout
    while driver.execute_script("return document.readyState") != "complete":
        assert time.monotonic() < deadline, f"{page} never finished loading"
        time.sleep(0.05)
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


@pytest.mark.slow
@pytest.mark.browser
def test_index_page_in_a_browser(site: Path, browser) -> None:
    severe = open_page(browser, site / "index.html")
    assert not severe, severe
    assert browser.title == f"coopreach {coopreach.__version__}"  # furo: the root page's title
    heading = browser.execute_script("return document.querySelector('h1').textContent")
    assert heading.rstrip("¶#").strip() == "coopreach"
    browser.save_screenshot(str(SCREENSHOTS["index"]))


@pytest.mark.slow
@pytest.mark.browser
def test_tutorial_page_in_a_browser(site: Path, browser) -> None:
    severe = open_page(browser, site / "adding_a_term.html")
    assert not severe, severe
    assert browser.title.startswith("Adding a term")
    browser.save_screenshot(str(SCREENSHOTS["adding_a_term"]))


@pytest.mark.slow
@pytest.mark.browser
def test_guide_pages_in_a_browser(site: Path, browser) -> None:
    """Every guide page loads without a console error, under its own title."""
    for page in GUIDE_PAGES:
        severe = open_page(browser, site / "guide" / f"{page}.html")
        assert not severe, (page, severe)
        heading = browser.execute_script("return document.querySelector('h1').textContent")
        assert browser.title.startswith(heading.rstrip("¶#").strip()), (page, browser.title)
        if page == "results":
            browser.save_screenshot(str(SCREENSHOTS["guide"]))


@pytest.mark.slow
@pytest.mark.browser
def test_architecture_picture_is_drawn(site: Path, browser) -> None:
    severe = open_page(browser, site / "architecture.html")
    assert not severe, severe
    width = browser.execute_script(
        "const img = document.querySelector('img[src$=\"architecture.svg\"]');"
        "return img && img.complete ? img.naturalWidth : 0;")
    assert width > 0, "the architecture SVG did not load"


@pytest.mark.slow
@pytest.mark.browser
def test_math_is_typeset_offline(site: Path, browser) -> None:
    severe = open_page(browser, site / "api" / "closed_loop.html")
    deadline = time.monotonic() + 15.0
    while not browser.execute_script("return document.querySelector('mjx-container') !== null"):
        assert time.monotonic() < deadline, "MathJax typeset nothing"
        time.sleep(0.1)
    severe += [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not severe, severe
