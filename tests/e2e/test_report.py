"""``deltactl report``: one valid, self-contained, escaped HTML page per kind of results folder, and the
page as a person sees it in headless Chromium (no console errors, tables and images there and not blank)."""

import base64
import json
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from html.parser import HTMLParser

import numpy as np
import pytest
from PIL import Image

from deltactl.cli import main
from deltactl.contract import METRIC_KEYS
from deltactl.errors import InvalidInput
from deltactl.visual.report import markdown_html, write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
VOID = {"meta", "img", "br", "hr", "wbr", "link", "input", "source"}


class _Checker(HTMLParser):
    """Tags balance; every src is a data: URI; every href a fragment."""

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.tags = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        for name, value in attrs:
            if name == "src" and not value.startswith("data:"):
                self.errors.append(f"external src {value[:60]}")
            if name == "href" and not value.startswith("#"):
                self.errors.append(f"external href {value}")
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
        else:
            self.stack.pop()


def check_html(text):
    c = _Checker()
    c.feed(text)
    c.close()
    assert not c.errors and not c.stack, (c.errors, c.stack)
    assert text.startswith("<!DOCTYPE html>") and "http://" not in text and "https://" not in text
    return c.tags


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory):
    """A real `deltactl compare` folder (short run), in a folder whose name needs escaping."""
    out = tmp_path_factory.mktemp("rep") / "run <&> 'x'"
    assert main(["compare", "--duration", "0.1", "--out", str(out)]) == 0
    return out


def test_compare_report_is_valid_self_contained_and_complete(compare_dir):
    path = write_report(compare_dir)
    text = path.read_text()
    tags = check_html(text)
    assert "run &lt;&amp;&gt; &#x27;x&#x27;" in text and "<&>" not in text
    imgs = [a for t, a in tags if t == "img"]
    assert len(imgs) == 5  # comparison.png, the animation, each controller's figure
    assert sum(a["src"].startswith("data:image/gif;base64,") for a in imgs) == 1
    assert (compare_dir / "animation.gif").is_file()  # made because it was missing
    table = json.loads((compare_dir / "comparison.json").read_text())
    for key in METRIC_KEYS:
        assert re.sub("<wbr>", "", text).count(key) >= 1
    for label in ("CTC + PD", "SMC", "NN-SMC"):
        assert f"<td>{label}</td>" in text
    assert f"{table['smc']['rms_joint_error_rad']:.4g}" in text
    assert table["ctc"]["source_hash"] in text and table["ctc"]["casadi_version"] in text


def test_an_existing_animation_is_embedded_unless_stale(compare_dir, tmp_path):
    folder = tmp_path / "r"
    shutil.copytree(compare_dir / "smc", folder)
    Image.new("RGB", (8, 8), (10, 200, 30)).save(folder / "animation.gif")
    text = write_report(folder).read_text()
    check_html(text)
    with open(folder / "animation.gif", "rb") as f:
        assert base64.b64encode(f.read()).decode() in text
    assert "Simulation: SMC" in text and text.count("<tr>") >= 2
    old = (folder / "trajectory.csv").stat().st_mtime - 60
    os.utime(folder / "animation.gif", (old, old))  # older than the results (a rerun with --force)
    text = write_report(folder).read_text()
    with Image.open(folder / "animation.gif") as im:
        assert im.size == (640, 560)  # remade from the results


SUMMARY_MD = """# Monte-Carlo sweep: 3 samples x 2 controllers

**Partial**: 3 of 4 samples done; rerun the same command to finish.

- Controllers' model: the paper's m1, each x a factor U(0.7, 1.3).
- A diverged run counts as worse than any finite value (shown as *diverged*).

## Wins on RMS joint error, and divergences

| controller | wins | diverged runs |
|---|---:|---:|
| SMC | 0.333 | 0 of 3 |
| NN-SMC <x> | 0.667 | 1 of 3 |
"""


def test_markdown_subset():
    h = markdown_html(SUMMARY_MD, shift=1)
    assert "<h2>Monte-Carlo sweep: 3 samples x 2 controllers</h2>" in h
    assert "<p><strong>Partial</strong>: 3 of 4 samples" in h
    assert h.count("<li>") == 2 and "<em>diverged</em>" in h
    assert "<h3>Wins on RMS joint error, and divergences</h3>" in h
    assert '<td class="num">0.667</td>' in h and "<td>NN-SMC &lt;x&gt;</td>" in h
    assert h.count("<tr>") == 3 and "---" not in h


def test_sweep_and_plan_folders(tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "sweep.json").write_text(json.dumps({"samples": 4, "seed": 0, "mass_mismatch": [0.7, 1.3]}))
    (sweep / "summary.md").write_text(SUMMARY_MD)
    Image.new("RGB", (40, 30), (200, 20, 20)).save(sweep / "summary.png")
    text = write_report(sweep).read_text()
    check_html(text)
    assert "<h4>Wins on RMS joint error" in text and "<td>mass_mismatch</td>" in text and "0.7, 1.3" in text
    plan = tmp_path / "plan"
    plan.mkdir()
    (plan / "plan.json").write_text(json.dumps({"cycle_time_s": 0.42, "method": "optimal"}))
    text = write_report(plan).read_text()  # no figure.png yet: said so, not an error
    check_html(text)
    assert "<td>cycle_time_s</td>" in text and "figure.png is missing" in text


@pytest.mark.parametrize("how", ["empty", "file", "corrupt comparison", "absent"])
def test_not_a_results_folder(tmp_path, capsys, how):
    target = tmp_path / "d"
    if how == "file":
        target.write_text("x")
    elif how != "absent":
        target.mkdir()
    if how == "corrupt comparison":
        (target / "comparison.json").write_text("[1, 2")
    with pytest.raises(InvalidInput):
        write_report(target)
    assert main(["report", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("deltactl: error: ") and err.count("\n") == 1
    assert not (tmp_path / "d" / "report.html").exists() if target.is_dir() else True


# -- in a browser ---------------------------------------------------------------------------------------

class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe (fds 3 and 4, NUL-ended JSON)."""

    def __init__(self, timeout=60.0):
        self.deadline = time.monotonic() + timeout
        self.profile = tempfile.mkdtemp(prefix="deltactl-chromium-")
        to_chrome, self._w = os.pipe()
        self._r, from_chrome = os.pipe()

        def fds():  # in the child: our pipe ends as fds 3 and 4 (dup first: either may already be 3 or 4)
            a, b = os.dup(to_chrome), os.dup(from_chrome)
            os.dup2(a, 3)
            os.dup2(b, 4)

        flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--hide-scrollbars", "--remote-debugging-pipe", f"--user-data-dir={self.profile}"]
        self.proc = subprocess.Popen([CHROMIUM, *flags], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, preexec_fn=fds, close_fds=False)
        os.close(to_chrome)
        os.close(from_chrome)
        self.buf, self.events, self.next_id, self.session = b"", [], 0, None

    def _message(self):
        while b"\0" not in self.buf:
            left = self.deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("Chromium did not answer in time")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise RuntimeError("Chromium closed the pipe")
            self.buf += chunk
        raw, self.buf = self.buf.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method, **params):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if self.session and not method.startswith(("Target.", "Browser.")):
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            m = self._message()
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def wait_for(self, method):
        while not any(e.get("method") == method for e in self.events):
            self.events.append(self._message())

    def close(self):
        try:
            self.send("Browser.close")
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._r)
        os.close(self._w)
        shutil.rmtree(self.profile, ignore_errors=True)


PROBE = """JSON.stringify({
  images: [...document.images].map(i => ({complete: i.complete, w: i.naturalWidth, h: i.naturalHeight,
           box: (r => [r.left + scrollX, r.top + scrollY, r.width, r.height])(i.getBoundingClientRect())})),
  tables: [...document.querySelectorAll('table')].map(t => ({rows: t.rows.length,
           box: (r => [r.left + scrollX, r.top + scrollY, r.width, r.height])(t.getBoundingClientRect())})),
  height: document.documentElement.scrollHeight, width: document.documentElement.scrollWidth,
  title: document.title})"""


def render(path, width=1280):
    """Load ``path`` in Chromium; return (page facts from the DOM, full-page screenshot, problems)."""
    browser = Chromium()
    try:
        target = browser.send("Target.createTarget", url="about:blank")["targetId"]
        browser.session = browser.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            browser.send(f"{domain}.enable")
        browser.send("Emulation.setDeviceMetricsOverride", width=width, height=900, deviceScaleFactor=1,
                     mobile=False)
        browser.send("Page.navigate", url=path.resolve().as_uri())
        browser.wait_for("Page.loadEventFired")
        facts = json.loads(browser.send("Runtime.evaluate", expression=PROBE, returnByValue=True)["result"]
                           ["value"])
        shot = browser.send("Page.captureScreenshot", format="png", captureBeyondViewport=True,
                            clip={"x": 0, "y": 0, "width": width, "height": facts["height"], "scale": 1})
    finally:
        browser.close()
    problems = []
    for e in browser.events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.exceptionThrown" or (m == "Runtime.consoleAPICalled" and p.get("type") == "error"):
            problems.append(json.dumps(p)[:300])
        elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
            problems.append(p["entry"]["text"])
        elif m == "Network.requestWillBeSent" and not p["request"]["url"].startswith(("file:", "data:")):
            problems.append(f"network request {p['request']['url']}")
        elif m == "Network.loadingFailed":
            problems.append(f"load failed: {p.get('errorText')}")
    import io

    return facts, np.asarray(Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB")), problems


def _need_chromium():
    if CHROMIUM:
        return
    if os.environ.get("CI"):
        pytest.fail("chromium is not installed (CI installs it in .ci/run: apt-get install chromium)")
    pytest.skip("chromium is not installed (apt-get install chromium); CI runs this test")


def _colours(region):
    """Number of distinct colours in an (h, w, 3) uint8 region."""
    rgb = region.reshape(-1, 3).astype(np.int32)
    return len(np.unique((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]))


def _busy(region):
    """A region is drawn, not blank: many distinct colours and a spread of brightness."""
    return _colours(region) > 20 and float(region.std()) > 15


def test_the_report_as_a_person_sees_it(compare_dir, measured):
    _need_chromium()
    path = compare_dir / "report.html"
    if not path.exists():
        write_report(compare_dir)
    t0 = time.perf_counter()
    facts, shot, problems = render(path)
    measured("report page in headless Chromium (load, probe, screenshot)", time.perf_counter() - t0, "s")
    assert problems == []
    assert facts["title"].startswith("Controller comparison") and facts["width"] <= 1280  # nothing overflows
    assert shot.shape[1] == 1280 and shot.shape[0] == facts["height"] > 2000
    assert len(facts["images"]) == 5
    for img in facts["images"]:
        x, y, w, h = (int(round(v)) for v in img["box"])
        assert img["complete"] and img["w"] > 100 and w > 300 and h > 100, img
        assert _busy(shot[y:y + h, x:x + w]), f"image at {img['box']} is blank"
    rows = sorted(t["rows"] for t in facts["tables"])
    assert 4 in rows  # the metrics: a header and one row per controller
    for t in facts["tables"]:
        x, y, w, h = (int(round(v)) for v in t["box"])
        assert w > 50 and h > 20 and _colours(shot[y:y + h, x:x + w]) > 5  # text on the cells' background
