"""A wheel, not only the editable install, carries everything a trial needs."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from tests.support import REPO


def _declared_packages() -> set[str]:
    text = (REPO / "pyproject.toml").read_text()
    block = re.search(r"^packages = \[(.*?)\]", text, re.S | re.M)
    assert block, "pyproject.toml lists no packages"
    return set(re.findall(r'"([\w.]+)"', block.group(1)))


def test_pyproject_lists_every_package():
    on_disk = {".".join(p.parent.relative_to(REPO).parts)
               for p in (REPO / "drake_sa").rglob("__init__.py")}
    assert _declared_packages() == on_disk | {"drake_sa.models", "drake_sa.diagrams"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(REPO),
                            "-w", str(out)], capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    return next(out.glob("drake_sa-*.whl"))


def test_the_wheel_carries_the_models_and_scenarios(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in ("drake_sa/models/package.xml", "drake_sa/models/jaco/j2s7s300.urdf",
                   "drake_sa/models/scene/table.sdf", "drake_sa/models/scene/markers.csv",
                   "drake_sa/diagrams/default.yaml", "drake_sa/diagrams/dense.yaml"):
        assert needed in names


def test_a_wheel_install_runs_a_trial(wheel, tmp_path):
    # A scratch venv with the wheel alone; its dependencies (Drake, numpy, OpenCV) come from this
    # interpreter's site-packages by a .pth line, which does not run the editable install's hooks.
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; "
                              "print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # The scratch venv's own pip, as a user installs a wheel (this pip's --python re-runs it
    # under the scratch interpreter, and once under load left no console script).
    install = subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index",
                              "-q", str(wheel)], capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stdout + install.stderr
    script = venv / "bin" / "drake-sa"
    assert script.is_file(), f"pip installed no {script}: {install.stdout}{install.stderr}"
    out = tmp_path / "run"
    run = subprocess.run([str(script), "simulate", "--duration", "2",
                          "--no-meshcat", "--condition", "shared", "--out", str(out)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr
    where = subprocess.run([str(python), "-c", "import drake_sa; print(drake_sa.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path).stdout
    assert where.startswith(purelib), where  # the wheel's copy ran, not the checkout's
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["sim_time_s"] == pytest.approx(2.0) and not metrics["diverged"]
