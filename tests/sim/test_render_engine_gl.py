"""Drake's GL renderer draws the world camera as VTK does: the same pixel convention, the same
markers found where VTK's image has them, the camera pose to the same few millimetres.

A process renders with one of them (drake_sa.gaze.systems.world_camera), so each renderer runs
tests/sim/render_probe.py in a process of its own; GL's under an X display: $DISPLAY, or a
private Xvfb started here.
"""

import json
import os
import select
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.errors import ScenarioError
from drake_sa.sim.scenario import load_scenario

PROBE = Path(__file__).with_name("render_probe.py")


@pytest.fixture(scope="module")
def display():
    """An X display for the GL renderer: the session's, or a private Xvfb's."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no X display and no Xvfb (apt-get install xvfb) for the GL renderer")
    read_end, write_end = os.pipe()
    server = subprocess.Popen([xvfb, "-displayfd", str(write_end), "-screen", "0",
                               "1280x1024x24", "-nolisten", "tcp"], pass_fds=(write_end,),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_end)
    try:
        ready, _, _ = select.select([read_end], [], [], 30.0)
        number = os.read(read_end, 16).decode().strip() if ready else ""
        if not number:
            pytest.fail("Xvfb did not report a display within 30 s")
        yield f":{number}"
    finally:
        os.close(read_end)
        server.terminate()
        server.wait(10)


def _probe(display: str, *args: str) -> dict:
    env = {**os.environ, "DISPLAY": display}
    done = subprocess.run([sys.executable, str(PROBE), *args], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_gl_renders_in_the_pixel_convention_of_render_intrinsics(display):
    measured = _probe(display, "principal-point", "gl")
    assert measured["pixels"] > 1000
    np.testing.assert_allclose(measured["centroid"], measured["principal_point"], atol=0.05)


@pytest.fixture(scope="module")
def views(display, tmp_path_factory):
    out = tmp_path_factory.mktemp("renders")
    return {renderer: (_probe(display, "trial", renderer, str(out / f"{renderer}.npy")),
                       np.load(out / f"{renderer}.npy").astype(float))
            for renderer in ("vtk", "gl")}


def test_gl_and_vtk_images_agree_and_show_the_same_markers(views):
    (vtk, vtk_gray), (gl, gl_gray) = views["vtk"], views["gl"]
    # The shading is the same; the tags' texture is filtered differently (GL mipmaps it).
    assert np.abs(gl_gray - vtk_gray).mean() < 1.0
    assert len(vtk["markers"]) >= 6 and set(gl["markers"]) == set(vtk["markers"])
    for marker_id, corners in vtk["markers"].items():
        assert np.abs(np.subtract(gl["markers"][marker_id], corners)).max() < 3.0, marker_id


def test_gl_localises_the_camera_as_well_as_vtk(views):
    for renderer, (probe, _) in views.items():
        error = np.array(probe["camera_pose_error"])
        assert len(error) == 15, renderer
        # Measured (1280x720, the default scene): median 1.8 mm / 0.09° with VTK, 2.0 mm /
        # 0.12° with GL; every frame within 7.1 mm and 0.36°.
        assert np.median(error[:, 0]) < 0.005 and error[:, 0].max() < 0.01, renderer
        assert np.median(error[:, 1]) < 0.25 and error[:, 1].max() < 0.5, renderer


def test_gl_without_a_display_is_refused_naming_the_key(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    path = tmp_path / "gl.yaml"
    default = DEFAULT_SCENARIO.read_text()
    path.write_text(default + "gaze:\n  renderer: gl\n")
    line = len(default.splitlines()) + 2
    with pytest.raises(ScenarioError, match=rf"gl.yaml:{line}: gaze\.renderer: .*DISPLAY is not "
                       "set.*xvfb-run"):
        load_scenario(path)
    # Without rendering (projected localisation) there is nothing to refuse.
    path.write_text(default + "gaze:\n  renderer: gl\n  localization: projected\n")
    assert load_scenario(path).gaze.renderer == "gl"
