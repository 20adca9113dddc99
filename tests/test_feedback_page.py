"""feedback.html and class_report.html in a real headless Chromium: they load without network, the key
text is there, pictures are embedded, and the screenshot is not blank."""
from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest
from PIL import Image

pytestmark = pytest.mark.slow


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


def test_feedback_page_renders_in_chromium(pages, tmp_path):
    browser = chromium()
    page = pages / "carla_buggy" / "feedback.html"
    dom = browse(browser, page, tmp_path, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    for text in ("Feedback for carla_buggy", "fk_chain", "forward_kinematics", "Hint:", "Gimbal lock is not handled",
                 "Expected", "Received"):
        assert text in dom.stdout, text
    shot = tmp_path / "feedback.png"
    done = browse(browser, page, tmp_path, f"--screenshot={shot}", "--window-size=1100,2400")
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
