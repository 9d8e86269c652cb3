"""Tests of drake_flexloop.plots.animation and of ``drake-flexloop animate`` (the browser test is test_browser.py)."""

import os
import re

import numpy as np
import pytest

from drake_flexloop.plots.animation import (
    MESHCAT_HOST,
    animation_frames,
    animation_html,
    exaggerated_polylines,
    rig_figure,
    start_meshcat,
)
from drake_flexloop.cli import main
from drake_flexloop.experiments.simulation import apply_overrides, run_scenario
from drake_flexloop.model.kinematics import body_polylines, close_loop
from drake_flexloop.model.modal import reference_configuration
from drake_flexloop.model.rig import build_rig
from drake_flexloop.experiments.scenario import load_scenario

#: http(s) strings inside the viewer's inlined JavaScript that load nothing when the page is shown:
#: an XML namespace name, two links in console messages, the link text of three.js's "WebXR not
#: available" button, and the controller-model path of three.js's WebXR support, fetched only
#: inside a VR session. Any other URL in the page fails the test.
INERT_VIEWER_URLS = {
    "http://www.w3.org/1999/xhtml",
    "https://developer.mozilla.org/en-US/docs/Web/Security/Secure_Contexts",
    "https://beej.us/blog/data/javascript-gamepad/",
    "https://immersiveweb.dev/",
    "https://cdn.jsdelivr.net/npm/@webxr-input-profiles/assets@1.0/dist/profiles",
}
URL = re.compile(r"https?://[^\s\"'<>)\\]+")


def own_listening_sockets():
    """(local address, port) of the TCP sockets this process has listening (from /proc)."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        m = re.fullmatch(r"socket:\[(\d+)\]", target)
        if m:
            inodes.add(m.group(1))
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        with open(table) as f:
            for line in f.read().splitlines()[1:]:
                fields = line.split()
                if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                    addr, port = fields[1].split(":")
                    out.add((addr, int(port, 16)))
    return out


LOOPBACK = {"0100007F", "00000000000000000000000001000000"}  # 127.0.0.1 and ::1 as /proc prints them
needs_proc = pytest.mark.skipif(not os.path.exists("/proc/net/tcp"), reason="reads sockets from Linux's /proc")


@pytest.fixture(scope="module")
def rig2():
    """The testbed rig with 2 modes per link (the simulation model)."""
    from drake_flexloop.model.rig_loading import load_rig

    return build_rig(load_rig(), modes_per_link=2)


@pytest.fixture(scope="module")
def short_run():
    """0.3 s of the paper's x-translation (C1 = 0.5) on the design plant."""
    sc = apply_overrides(load_scenario("x_translation_c050"), duration=0.3)
    return run_scenario(sc)


@pytest.fixture(scope="module")
def page(short_run):
    """The HTML animation of :func:`short_run`."""
    return animation_html(short_run, exaggerate=20.0)


def deformed_configuration(rig, seed=3, scale=2e-3):
    """A closed configuration near the reference pose with random elastic coordinates."""
    rng = np.random.default_rng(seed)
    q = reference_configuration(rig)
    q[6:] = scale * rng.standard_normal(rig.n_e)
    q, _ = close_loop(rig, q)
    return q


def test_exaggeration_one_is_the_true_shape(rig2):
    """K = 1 reproduces kinematics.body_polylines to rounding."""
    q = deformed_configuration(rig2)
    for a, b in zip(exaggerated_polylines(rig2, q, 1.0, 21), body_polylines(rig2, q, 21)):
        np.testing.assert_allclose(a, b, atol=1e-14)


def test_exaggeration_keeps_joints_and_scales_the_offset_from_the_chord(rig2):
    """End points stay at the joints for any K; the offset from each chord grows exactly K times."""
    q = deformed_configuration(rig2)
    K = 25.0
    true = body_polylines(rig2, q, 21)
    drawn = exaggerated_polylines(rig2, q, K, 21)
    for b, (t, d) in enumerate(zip(true, drawn)):
        np.testing.assert_allclose(d[[0, -1]], t[[0, -1]], atol=1e-14)
        u = (t[-1] - t[0]) / np.linalg.norm(t[-1] - t[0])
        n = np.array([-u[1], u[0]])
        np.testing.assert_allclose((d - t[0]) @ u, (t - t[0]) @ u, atol=1e-13)
        np.testing.assert_allclose((d - t[0]) @ n, K * ((t - t[0]) @ n), atol=1e-13)
    # the drawn loop still closes: B5 ends at joint 6 on the ground
    np.testing.assert_allclose(drawn[4][-1], rig2.joint6_position, atol=1e-9)


def test_exaggeration_must_be_positive(rig2):
    """A zero or negative factor is refused, naming the argument."""
    with pytest.raises(ValueError, match="exaggerate"):
        exaggerated_polylines(rig2, deformed_configuration(rig2), 0.0)


def test_frames_cover_the_run_at_the_frame_rate(short_run):
    """Frames run from 0 to the end of the run at 1/fps, with rho, rho_d and six joints each."""
    f = animation_frames(short_run, fps=50.0, exaggerate=5.0, n_link_segments=8)
    np.testing.assert_allclose(f.t, np.arange(16) / 50.0)
    assert f.rho.shape == (16, 3) and f.rho_d.shape == (16, 3) and f.joints.shape == (16, 6, 2)
    assert len(f.polylines) == 16 and all(len(p) == 5 for p in f.polylines)
    # rotor + 8 link segments + stator per flexible body
    assert f.polylines[0][0].shape == (8 + 3, 2)
    np.testing.assert_allclose(f.rho[0], short_run.signals["rho"][0], atol=1e-12)
    assert 0.0 < f.max_tip_deflection < 0.1


def test_page_is_standalone(page):
    """The page links no script, style or image from the network; every URL in it is a known inert string."""
    assert page.lstrip().lower().startswith("<!doctype html") or page.lstrip().lower().startswith("<html")
    assert not re.search(r"<[^>]+\s(?:src|href)\s*=\s*[\"']?\s*(?:https?:)?//", page, re.IGNORECASE)
    assert not re.search(r"url\(\s*[\"']?\s*(?:https?:)?//", page, re.IGNORECASE)
    assert not re.search(r"\bimport\s*(?:\(|[^;]*\bfrom)\s*[\"']https?:", page)
    assert set(URL.findall(page)) <= INERT_VIEWER_URLS, set(URL.findall(page)) - INERT_VIEWER_URLS


def test_page_carries_the_caption(page):
    """The caption names the scenario, the plant and the exaggeration factor."""
    assert "x_translation_c050" in page
    assert "design plant" in page
    assert "deformation x20 " in page


@needs_proc
def test_meshcat_listens_on_loopback_only():
    """The server that the animation starts binds to 127.0.0.1 or ::1, never to every interface."""
    before = own_listening_sockets()
    meshcat = start_meshcat()
    try:
        new = own_listening_sockets() - before
        assert new, "Meshcat opened no listening socket"
        assert {addr for addr, _ in new} <= LOOPBACK, new
        assert meshcat.port() in {port for _, port in new}
        assert MESHCAT_HOST == "localhost"
    finally:
        del meshcat
    assert own_listening_sockets() == before


@needs_proc
def test_animation_shuts_its_server_down(short_run):
    """After animation_html returns, this process listens on no port it did not listen on before."""
    before = own_listening_sockets()
    animation_html(short_run, fps=10.0)
    assert own_listening_sockets() == before


def test_rig_figure_draws_the_reference_pose(rig2):
    """The labelled drawing has one axes in equal aspect with the payload pose in its labels."""
    fig = rig_figure(rig2)
    (ax,) = fig.axes
    assert ax.get_aspect() == 1.0
    texts = " ".join(t.get_text() for t in ax.texts)
    assert "joint 6" in texts and "-0.3 m, 0.8 m" in texts


# ---------------------------------------------------------------------------
# drake-flexloop animate
# ---------------------------------------------------------------------------


@needs_proc
def test_cli_animate_writes_the_page(tmp_path, capsys):
    """``animate x_translation_c050 --duration 0.2 --out FILE`` writes a standalone page and says so."""
    out = tmp_path / "sub" / "x.html"
    before = own_listening_sockets()
    status = main(["animate", "x_translation_c050", "--duration", "0.2", "--exaggerate", "15", "--out", str(out)])
    stdout, _ = capsys.readouterr()
    assert status == 0
    text = out.read_text(encoding="utf-8")
    assert "deformation x15 " in text and set(URL.findall(text)) <= INERT_VIEWER_URLS
    assert "wrote" in stdout and "x.html" in stdout
    assert own_listening_sockets() == before


def test_cli_animate_truth_plant(tmp_path, capsys):
    """--plant truth animates the full flexible loop instead of the scenario's design plant."""
    out = tmp_path / "truth.html"
    assert main(["animate", "x_translation_c050", "--plant", "truth", "--duration", "0.1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert "truth plant" in out.read_text(encoding="utf-8")


def test_cli_animate_bad_scenario_is_one_line(tmp_path, capsys):
    """A missing scenario file is exit status 2 with one stderr line and no file written."""
    out = tmp_path / "none.html"
    assert main(["animate", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2
    _, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("drake-flexloop animate: error:"), err
    assert not out.exists()


@pytest.mark.parametrize("flag", [["--exaggerate", "0"], ["--exaggerate", "x"], ["--plant", "rigid"]])
def test_cli_animate_usage_errors(capsys, flag):
    """A non-positive --exaggerate or an unknown --plant is a usage error (exit 2, one line)."""
    with pytest.raises(SystemExit) as exc:
        main(["animate", "x_translation_c050", *flag])
    assert exc.value.code == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1, err
