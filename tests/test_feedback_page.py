"""feedback.html and class_report.html in a real headless Chromium: they load without network, the key
text is there, pictures are embedded, and the screenshot is not blank."""
from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess

import pytest
from PIL import Image

# the tests reading `graded_examples` run in one process: the other, instead of waiting while it is made, runs the rest
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("examples")]


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    if os.environ.get("KINEGRADE_REQUIRE_BROWSER"):
        pytest.fail("KINEGRADE_REQUIRE_BROWSER is set but no chromium is installed")
    pytest.skip("no headless Chromium here (Debian: apt-get install chromium)")


def browse(browser: str, page, tmp_path, *args: str) -> subprocess.CompletedProcess:
    profile = tmp_path / "profile"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",
           *args, page.as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def pages(graded_examples):
    return graded_examples


def test_feedback_page_is_self_contained(pages):
    page = (pages / "carla_buggy" / "feedback.html").read_text()
    assert not re.search(r"(src|href)=['\"]?(https?:)?//", page), "the page must not load anything from outside"
    assert page.count("data:image/png;base64,") >= 3  # frames for rot_y / euler, skeletons for both FK functions


#: Measures, in the browser, where the parts of the page are; written into the page for --dump-dom.
LAYOUT_SCRIPT = """<script>
window.addEventListener('load', () => {
  const box = (el) => { if (!el) return null; const r = el.getBoundingClientRect();
    return {left: r.left, right: r.right, top: r.top, width: r.width, height: r.height,
            natural: el.naturalWidth || 0}; };
  const out = {nav: box(document.querySelector('nav')), compare: box(document.querySelector('.compare')),
               picture: box(document.querySelector('.beside figure img')),
               caseText: box(document.querySelector('.beside .main')),
               scrollWidth: document.documentElement.scrollWidth, viewport: window.innerWidth};
  const pre = document.createElement('pre'); pre.id = 'layout'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def layout_of(browser: str, page, tmp_path, width: int) -> dict:
    probe = tmp_path / f"probe-{width}.html"
    probe.write_text(page.read_text().replace("</body>", LAYOUT_SCRIPT + "</body>"))
    dom = browse(browser, probe, tmp_path, "--dump-dom", f"--window-size={width},1600", "--virtual-time-budget=5000")
    assert dom.returncode == 0, dom.stderr[-2000:]
    found = re.search(r"<pre id=\"layout\">(.*?)</pre>", dom.stdout, re.S)
    assert found, "the layout probe did not run"
    return json.loads(html.unescape(found.group(1)))


@pytest.mark.parametrize("width", [1280, 800])
def test_feedback_page_parts_are_inside_the_page(pages, tmp_path, width):
    browser = chromium()
    measured = layout_of(browser, pages / "carla_buggy" / "feedback.html", tmp_path, width)
    assert measured["scrollWidth"] <= measured["viewport"], "the page scrolls sideways"
    for part in ("nav", "compare", "picture"):
        box = measured[part]
        assert box is not None, f"no {part} on the page"
        assert box["width"] > 0 and box["height"] > 0 and box["left"] >= 0 and box["right"] <= width, (part, box)
    picture = measured["picture"]
    # pictures are drawn at 100 dpi with 10 pt text: shown at >= 72 % of their size, text is >= 10 px
    assert picture["width"] >= 0.72 * picture["natural"], picture
    if width >= 1280:  # on a wide page the picture stands beside its case, not below it
        assert picture["left"] >= measured["caseText"]["right"] - 1 and picture["top"] < measured["caseText"]["top"] + 400


def test_feedback_page_renders_in_chromium(pages, tmp_path):
    browser = chromium()
    page = pages / "carla_buggy" / "feedback.html"
    dom = browse(browser, page, tmp_path, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    for text in ("Feedback for carla_buggy", "fk_chain", "forward_kinematics", "Hint:", "Gimbal lock is not handled",
                 "Expected", "Received (yours)", "Contents", "position error (m)"):
        assert text in dom.stdout, text
    shot = tmp_path / "feedback.png"
    done = browse(browser, page, tmp_path, f"--screenshot={shot}", "--window-size=1280,2400")
    assert done.returncode == 0 and shot.exists(), done.stderr[-2000:]
    image = Image.open(shot).convert("RGB")
    colors = image.getcolors(maxcolors=1 << 20)
    assert len(colors) > 50, "the screenshot is blank"
    non_white = sum(n for n, rgb in colors if sum(rgb) < 720)
    assert non_white > 0.01 * image.width * image.height


def test_class_report_renders_in_chromium(pages, tmp_path):
    browser = chromium()
    report = pages / "class_report.html"
    assert "fk_placement_rotation" in (pages / "class_report.md").read_text()
    dom = browse(browser, report, tmp_path, "--dump-dom")
    assert dom.returncode == 0 and "Most frequent misconceptions" in dom.stdout
    assert "gimbal_lock" in dom.stdout and "score histogram" in dom.stdout
    assert "pass rate per function, lowest first" in dom.stdout
    # the misconception table links to the function's pass-rate row
    link = re.search(r"<a href=\"#(rate-01_rotations-matrix_to_euler)\">", dom.stdout)
    assert link and f'id="{link.group(1)}"' in dom.stdout
