"""The results page (pmarm.report.html): written by a real ``pmarm run``, its tables equal to the
CSV files beside them, and loaded in headless Chromium (Debian's ``chromium`` and
``chromium-driver``; skipped only where they are absent): no console error, every figure
shown, the 3D view drawn."""

from __future__ import annotations

import io
import shutil
from decimal import Decimal
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

import pmarm
from pmarm.experiment import Scenario
from pmarm.report.html import write_report


def pmarm_colour(name: str) -> str:
    """Controller ``name``'s colour on the page (the figures'), as #rrggbb."""
    from matplotlib.colors import to_hex

    from pmarm.report.figures import colour

    return to_hex(colour(name))

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A real run with a trial that ends early: pd diverges at 0.44 s on the paper's scenario
    (its tables and the page must say so), 0.6 s trials (past rho = 0.5 s, where the tables'
    errors start)."""
    out = tmp_path_factory.mktemp("page") / "run"
    return pmarm.run(out, Scenario.paper().replace(T=0.6, trials=2), controllers=["ilbc", "pd"])


class _Tables(HTMLParser):
    """Every table of the page: {id: {"csv": file, "head": [...], "rows": [[(text, data-value
    or None), ...] per body row]}}, and the figures' file names."""

    def __init__(self):
        super().__init__()
        self.tables, self.imgs, self._id, self._row, self._cell = {}, [], None, None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._id = a["id"]
            self.tables[self._id] = {"csv": a.get("data-csv"), "head": [], "rows": []}
        elif tag == "tr" and self._id is not None:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = [a.get("data-value"), ""]
        elif tag == "img":
            self.imgs.append(a.get("data-file"))

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append((self._cell[1], self._cell[0]))
            self._cell = None
        elif tag == "tr" and self._row is not None:
            t = self.tables[self._id]
            if t["head"] or not self._row:
                t["rows"].append(self._row)
            else:
                t["head"] = [text for text, _ in self._row]
            self._row = None
        elif tag == "table":
            self._id = None


def assert_tables_are_their_csv(page):
    """Each table of the results page ``page`` is the CSV file it names: its rows (by label)
    and headers, its numbers unrounded (``data-value``) and as shown (rounded, or ``-`` for a
    missing one). Returns the number of tables checked."""
    p = _Tables()
    p.feed(page.read_text())
    assert p.tables
    for tid, t in p.tables.items():
        fr = pd.read_csv(page.parent / t["csv"], index_col=0, dtype=str, keep_default_na=False)
        assert t["head"] == [fr.index.name, *fr.columns], tid
        assert [r[0][0] for r in t["rows"]] == list(fr.index), tid
        for r, (_, want) in zip(t["rows"], fr.iterrows(), strict=True):
            for (text, value), column in zip(r[1:], fr.columns, strict=True):
                if value is None:  # a text cell
                    assert text == want[column], (tid, column)
                    continue
                v = float(want[column]) if want[column] else float("nan")
                assert np.array_equal(float(value), v, equal_nan=True), (tid, column)
                if np.isnan(v):
                    assert text == "-", (tid, column)
                else:  # shown rounded to its last digit (the text tables' format)
                    unit = 10.0 ** Decimal(text).as_tuple().exponent
                    assert abs(float(text) - v) <= 0.5 * unit * (1 + 1e-9), (tid, column)
    return len(p.tables), p


def _csv_numbers(path) -> np.ndarray:
    fr = pd.read_csv(path, index_col=0)
    return fr.select_dtypes("number").to_numpy(float)


def test_a_run_writes_the_page_and_the_csv_tables(run):
    out = run.out
    assert run.page == out / "index.html" and run.page.is_file()
    for name in ("summary.csv", "ilbc_trials.csv", "pd_trials.csv"):
        assert (out / name).is_file(), name
    summary = pd.read_csv(out / "summary.csv", index_col=0)
    assert list(summary.index) == ["ilbc", "pd"]
    assert summary.loc["pd", "last trial"].startswith("ended early: diverged")
    trials = pd.read_csv(out / "pd_trials.csv", index_col=0)
    assert list(trials.index) == [1, 2] and trials["status"].str.startswith("diverged").all()
    # the CSV is the table the run printed: its last trial's RMS as summary.txt shows it
    rms = summary.loc["ilbc", "RMS PMA (mm)"]
    assert f"| ilbc | {rms:.3f} |" in run.summary.read_text()


def test_the_page_holds_every_table_figure_and_the_scenario(run):
    text = run.page.read_text()
    # the comparison, learning and trial tables, each the CSV beside it
    n, p = assert_tables_are_their_csv(run.page)
    assert n == 4 and {t["csv"] for t in p.tables.values()} == {
        "summary.csv", "learning.csv", "ilbc_trials.csv", "pd_trials.csv"}
    pngs = sorted(f.name for f in run.out.glob("*.png"))
    assert pngs and sorted(p.imgs) == pngs
    assert 'name = "paper"' in text and "T = 0.6" in text  # the scenario as TOML
    assert "pd</b>: 0 of 2 trials ok; ended early: trials 1-2: diverged at t=0.4355 s" in text
    assert f"pmarm {pmarm.__version__}" in text
    assert "last trial of each controller (samples at psi: all trials)" in text  # summary.txt
    assert "<script src=" not in text  # no script from the network: plotly's is in the file


def test_statuses_group_the_trials_that_ended_the_same_way():
    from pmarm.report.html import _spans

    assert _spans([1, 2, 3, 5, 7, 8]) == "1-3, 5, 7-8" and _spans([4]) == "4"


def test_report_of_a_folder_that_is_not_a_run_is_refused(tmp_path):
    with pytest.raises(ValueError, match="holds no pmarm results file"):
        write_report(tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        write_report(tmp_path / "nothing")
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="is not a folder"):
        write_report(tmp_path / "file")


@pytest.mark.skipif(CHROMIUM is None or DRIVER is None,
                    reason="headless Chromium absent (Debian: apt-get install chromium chromium-driver)")
def test_the_page_renders_in_headless_chromium(run):
    webdriver = pytest.importorskip("selenium.webdriver")
    from PIL import Image
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--window-size=1400,1000"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        drv.get(run.page.as_uri())
        WebDriverWait(drv, 60).until(lambda d: d.execute_script(
            "return document.readyState === 'complete' && "
            "[...document.querySelectorAll('#learning0, #error0, #arm0')].every("
            "e => e.classList.contains('js-plotly-plot'))"))
        errors = [e for e in drv.get_log("browser") if e["level"] == "SEVERE"]
        assert errors == []
        imgs = drv.execute_script("return [...document.images].map("
                                  "i => [i.dataset.file, i.complete && i.naturalWidth > 0])")
        pngs = sorted(f.name for f in run.out.glob("*.png"))
        assert sorted(f for f, _ in imgs) == pngs and all(ok for _, ok in imgs)
        # nothing fetched: every resource the page loaded is in the file
        assert drv.execute_script("return performance.getEntriesByType('resource')"
                                  ".map(e => e.name)") == []
        # the tables as the browser shows them are summary.csv's numbers
        shown = drv.execute_script(
            "return [...document.querySelectorAll('#summary-0 tbody tr')].map(r => "
            "[...r.querySelectorAll('td[data-value]')].map(c => parseFloat(c.dataset.value)))")
        np.testing.assert_array_equal(np.array(shown, float), _csv_numbers(run.out / "summary.csv"))
        # the 3D view: a WebGL canvas, drawn (not one colour)
        scene = drv.find_element(By.CSS_SELECTOR, "#arm0 .gl-container canvas")
        drv.execute_script("arguments[0].scrollIntoView()", scene)

        def pixels():
            return np.asarray(Image.open(io.BytesIO(scene.screenshot_as_png)).convert("RGB"))

        shot = pixels()
        colours, counts = np.unique(shot.reshape(-1, 3), axis=0, return_counts=True)
        # a slender arm in a cube of axes: a few per cent of the canvas, in many shades
        assert shot.size and len(colours) > 20 and counts.max() < 0.99 * counts.sum()
        # the arm in the controller's colour (its backbone, PMAs and plates), not axes alone
        colour = np.array([int(pmarm_colour("ilbc")[i:i + 2], 16) for i in (1, 3, 5)])
        assert (np.abs(shot.astype(int) - colour).sum(axis=2) < 40).sum() > 200
        # scrubbing the time: the slider's last frame moves the arm (the drawn tip changes,
        # and so do the canvas's pixels)
        tip = ("const g = document.getElementById('arm0'); "
               "const x = Array.from(g._fullData[0].x); return x[x.length - 1];")
        before = drv.execute_script(tip)
        WebDriverWait(drv, 20).until(lambda d: d.execute_script(  # frames follow the plot
            "const g = document.getElementById('arm0'); "
            "return (g._transitionData._frames || []).length"))
        drv.execute_script("const g = document.getElementById('arm0'); const f = g._transitionData._frames; "
                           "Plotly.animate(g, [f[f.length - 1].name], "
                           "{mode: 'immediate', frame: {duration: 0, redraw: true}})"
                           ".then(() => { window.animated = 'done'; },"
                           " e => { window.animated = 'refused: ' + e; })")
        WebDriverWait(drv, 20).until(lambda d: d.execute_script("return window.animated"))
        assert drv.execute_script("return window.animated") == "done"
        assert drv.execute_script(tip) != before
        assert not np.array_equal(pixels(), shot)
        assert [e for e in drv.get_log("browser") if e["level"] == "SEVERE"] == []
    finally:
        drv.quit()
