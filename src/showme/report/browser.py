"""Opening a report in a real headless browser (Debian's chromium): a screenshot and the loaded DOM.

Used by the tests and ``benchmarks/bench_runner.py`` to check that the HTML report renders every
table and image from disk, without a server.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from showme.errors import ShowmeError

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def find_browser() -> str | None:
    return next((shutil.which(b) for b in BROWSERS if shutil.which(b)), None)


def _run(args: list[str], timeout: float, webgl: bool = False) -> subprocess.CompletedProcess:
    """The browser with ``args``; ``webgl``: WebGL on the CPU (SwiftShader), else no GPU at all."""
    browser = find_browser()
    if browser is None:
        raise ShowmeError("no headless browser found", None, "apt-get install chromium")
    gpu = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"] if webgl else ["--disable-gpu"]
    with tempfile.TemporaryDirectory() as profile:
        cmd = [browser, "--headless", "--no-sandbox", *gpu, "--hide-scrollbars",
               f"--user-data-dir={profile}", "--allow-file-access-from-files", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def loaded_dom(html_path: str | Path, timeout: float = 120, webgl: bool = False) -> str:
    """The DOM of the page after its load event (``--dump-dom``); ``webgl`` renders WebGL on the CPU."""
    url = Path(html_path).resolve().as_uri()
    res = _run(["--virtual-time-budget=5000", "--dump-dom", url], timeout, webgl)
    if res.returncode != 0 or "<html" not in res.stdout:
        raise ShowmeError(f"the browser could not open the page ({res.stderr.strip()[-300:]})", html_path)
    return res.stdout


def screenshot(html_path: str | Path, png: str | Path, width: int = 1400, height: int = 4000,
               timeout: float = 120, webgl: bool = False) -> Path:
    """A PNG screenshot of the page, ``width`` x ``height`` pixels (``webgl``: as in :func:`loaded_dom`)."""
    url = Path(html_path).resolve().as_uri()
    png = Path(png).resolve()
    res = _run([f"--window-size={width},{height}", "--virtual-time-budget=5000", f"--screenshot={png}", url],
               timeout, webgl)
    if not png.is_file():
        raise ShowmeError(f"the browser wrote no screenshot ({res.stderr.strip()[-300:]})", html_path)
    return png
