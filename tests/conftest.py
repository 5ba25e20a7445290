import math
import os
from pathlib import Path

import pytest

from pipeline.robot import load_robot
from pipeline.synthetic import cache
from pipeline.synthetic.footage import blurred_footage

SAMPLES = Path(__file__).resolve().parents[1] / "sample_videos"


def pytest_configure(config):
    """Rendered trials are kept in pytest's cache folder between runs (``pytest
    --cache-clear`` renders them again), unless the environment names another folder."""
    if getattr(config, "cache", None) is not None and cache.ENV not in os.environ:
        os.environ[cache.ENV] = str(config.cache.mkdir("rendered"))


@pytest.fixture(scope="session")
def demonstrator():
    return load_robot()


@pytest.fixture(scope="session")
def charged_angle():
    return math.radians(25.0)


@pytest.fixture(scope="session")
def samples():
    return SAMPLES


@pytest.fixture(scope="session")
def blurred_trial(demonstrator):
    """The demonstrator at 1000 fps, 1 ms exposure, 400x480, rendered once without noise."""
    return blurred_footage(demonstrator)


@pytest.fixture(scope="session")
def page_layout(tmp_path_factory):
    """How an HTML file lays out ``width`` px wide in Chromium: ``(page's scroll width, its
    client width, the elements that scroll sideways)``; ``None`` without Chromium."""
    import re
    import shutil
    import subprocess

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    folder = tmp_path_factory.mktemp("layout")

    def measure(page: Path, width: int = 1280):
        if chromium is None:
            return None
        probe = folder / f"probe_{len(list(folder.iterdir()))}.html"
        probe.write_text(f"""<!doctype html><title>waiting</title><body style="margin:0">
<iframe id="f" src="{page.as_uri()}" style="width:{width}px;height:900px;border:0"></iframe>
<script>document.getElementById("f").addEventListener("load", () => {{
  const d = document.getElementById("f").contentDocument;
  const side = [...d.querySelectorAll("*")].filter(e => e.scrollWidth > e.clientWidth + 1
      && getComputedStyle(e).overflowX != "visible").map(e => e.tagName);
  document.title = d.documentElement.scrollWidth + " " + d.documentElement.clientWidth
      + " " + side.join(",");
}});</script>""")
        dom = subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--allow-file-access-from-files",
             f"--user-data-dir={folder / 'profile'}", "--virtual-time-budget=5000",
             "--dump-dom", probe.as_uri()], capture_output=True, text=True,
            timeout=120).stdout
        scroll, client, *side = re.search(r"<title>([^<]*)</title>", dom).group(1).split(" ")
        return int(scroll), int(client), [s for s in side if s]

    return measure
