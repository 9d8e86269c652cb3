"""The HTML animation in a real headless browser: Debian's chromium loads it from disk, offline.

The session fixture :func:`browser` finds Chromium on PATH (or the executable
that ``DRAKE_FLEXLOOP_BROWSER`` names) and installs nothing: when there is no
browser the tests skip, saying so. Bringing the browser is the Makefile's
job: ``make test`` runs its ``browser-deps`` target first, which installs
Debian's chromium when it is missing, so CI on a fresh machine runs these
tests.

The screenshot and the page it shows stay in ``build/browser/`` of the
repository for a person to look at.
"""

import json
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import rgb_to_hsv
from matplotlib.image import imread

from drake_flexloop.plots.animation import PAYLOAD_RGB
from drake_flexloop.cli import main

REPO_ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow

BROWSER_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: Where the test leaves the page and its screenshot (under the untracked build/).
OUT_DIR = REPO_ROOT / "build" / "browser"
WINDOW = (1024, 768)
#: The browser flags of issue #7, the quiet-start flags of the machine notes, and a host
#: resolver that fails every name, so that the page renders with no network at all.
#: WebGL runs on Chromium's software fallback (SwiftShader) under --disable-gpu.
#: --run-all-compositor-stages-before-draw: without it about one headless start in seven
#: never took its screenshot here (Chromium 156, virtual time); with it, 22 of 22 did.
BROWSER_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-quic",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    f"--window-size={WINDOW[0]},{WINDOW[1]}",
    "--virtual-time-budget=5000",
    "--run-all-compositor-stages-before-draw",
)
#: Attempts and the time allowed to each (a hung start is killed with its process group and retried).
ATTEMPTS, ATTEMPT_TIMEOUT_S = 3, 120


def _find_browser() -> str | None:
    for name in (os.environ.get("DRAKE_FLEXLOOP_BROWSER"), *BROWSER_NAMES):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="session")
def browser() -> str:
    """The path of a Chromium executable; skips when there is none (this test installs nothing)."""
    found = _find_browser()
    if found:
        return found
    named = os.environ.get("DRAKE_FLEXLOOP_BROWSER")
    pytest.skip(f"no headless browser: none of {', '.join(BROWSER_NAMES)} is on PATH"
                + (f" and DRAKE_FLEXLOOP_BROWSER={named} is not an executable" if named else "")
                + "; `make browser-deps` installs Debian's chromium (as root), or set "
                "DRAKE_FLEXLOOP_BROWSER=/path/to/chrome")


def screenshot(browser: str, page: Path, png: Path, net_log: Path) -> str:
    """Load ``page`` from disk in a fresh profile and write a screenshot to ``png``; returns stderr.

    Each attempt runs in its own process group, killed whole if it overruns.
    """
    errors = []
    for _ in range(ATTEMPTS):
        with tempfile.TemporaryDirectory(prefix="flexloop-chromium-") as profile:
            cmd = [browser, *BROWSER_FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
                   f"--log-net-log={net_log}", page.resolve().as_uri()]
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    start_new_session=True)
            try:
                _, err = proc.communicate(timeout=ATTEMPT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                _, err = proc.communicate()
                errors.append(f"timed out after {ATTEMPT_TIMEOUT_S} s")
                continue
            if png.exists():
                return err
            errors.append(f"exit {proc.returncode}: {err[-1500:]}")
    pytest.fail(f"Chromium took no screenshot in {ATTEMPTS} attempts: {errors}")


def page_requests(net_log: Path) -> list[str]:
    """http(s) URLs that the page (not the browser's own services) asked for, from Chromium's NetLog."""
    log = json.loads(net_log.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    urls = []
    for event in log["events"]:
        params = event.get("params", {})
        url = params.get("url", "")
        if event["type"] == start and url.startswith(("http:", "https:")):
            if params.get("initiator") != "not an origin":  # browser-internal requests have no origin
                urls.append(url)
    return urls


def payload_pixels(rgb: np.ndarray, tol_deg: float = 8.0) -> np.ndarray:
    """Mask of pixels of the payload's colour: its hue within tol_deg, saturated and bright.

    Shading changes the brightness of the payload's faces, not their hue.
    """
    target = rgb_to_hsv(np.array(PAYLOAD_RGB, dtype=float) / 255.0)
    hsv = rgb_to_hsv(np.clip(rgb, 0.0, 1.0))
    dh = np.abs(hsv[..., 0] - target[0]) * 360.0
    dh = np.minimum(dh, 360.0 - dh)
    return (dh < tol_deg) & (hsv[..., 1] > 0.75) & (hsv[..., 2] > 0.5)


@pytest.fixture(scope="module")
def shot(browser):
    """``drake-flexloop animate diagrams/x_translation_c050.yaml``, loaded in Chromium: (png, RGB, stderr, NetLog)."""
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    page = OUT_DIR / "x_translation_c050.html"
    png = OUT_DIR / "x_translation_c050.png"
    net_log = OUT_DIR / "x_translation_c050.netlog.json"
    for f in (page, png, net_log):
        f.unlink(missing_ok=True)
    assert main(["animate", str(REPO_ROOT / "diagrams" / "x_translation_c050.yaml"), "--out", str(page)]) == 0
    stderr = screenshot(browser, page, png, net_log)
    print(f"\nscreenshot: {png}")
    return png, imread(png)[..., :3].astype(float), stderr, net_log


def test_screenshot_is_not_blank(shot):
    """The rendered page has the window's size, varied pixels and many colours (not a blank canvas)."""
    png, rgb, _, _ = shot
    assert rgb.shape[:2] == (WINDOW[1], WINDOW[0])
    assert rgb.std() > 0.05
    colours = np.unique((rgb * 255).round().astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 100, f"{png}: only {len(colours)} distinct colours"


def test_payload_is_drawn(shot):
    """Pixels of the payload's orange (255, 128, 0) cover a compact patch the size of a 0.6 m payload."""
    png, rgb, _, _ = shot
    mask = payload_pixels(rgb)
    n = int(mask.sum())
    assert n > 2000, f"{png}: {n} payload-coloured pixels"
    ys, xs = np.nonzero(mask)
    # the payload is 0.598 m long in a view of about 1.6 m: a patch of a few hundred pixels, not noise
    assert 150 < xs.max() - xs.min() < 800 and ys.max() - ys.min() < 400


def test_nothing_but_the_payload_is_orange(shot):
    """No other drawn object shares the payload colour: the orange pixels form one patch."""
    _, rgb, _, _ = shot
    mask = payload_pixels(rgb)
    ys, xs = np.nonzero(mask)
    box = (ys.max() - ys.min() + 1) * (xs.max() - xs.min() + 1)
    assert mask.sum() > 0.3 * box  # a filled (rotated) rectangle, not scattered specks


def test_page_loads_nothing_from_the_network(shot):
    """Chromium's NetLog shows no http(s) request made by the page (all host names fail to resolve anyway)."""
    _, _, _, net_log = shot
    assert page_requests(net_log) == []
