"""A non-editable install works: the wheel, installed into a fresh venv outside the checkout, puts its
command (pyproject.toml's [project.scripts]) into the venv with the commands of `python -m pipeline`, builds
the plant FMU from its packaged Modelica library, simulates the quick experiment, and runs one optimize epoch
of the quick profile (packaged, as its experiment) on a local Dask cluster with the profile's compiled
backend (closed_loop.c is package data), every writable cache outside the install.

The wheel is built as `pip wheel` builds it (an isolated build environment, from the package index, as
`make setup` installs). The fresh venv gets its third-party dependencies from this interpreter's
environment through a path file (installing casadi, dask, ... again would take minutes and change nothing
under test); the project itself comes only from the wheel, which the test checks.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

from pipeline.cli import MODULE_PROG

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def _run(command: list, cwd: Path, env: dict, timeout: float = 900) -> str:
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


def _source_copy(destination: Path) -> Path:
    """The project's files (tracked and new, not ignored) copied apart, so that building the wheel leaves
    nothing in the checkout."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO,
        capture_output=True,
        check=True,
    ).stdout.split(b"\0")
    for name in filter(None, (n.decode() for n in listed)):
        source = REPO / name
        if source.is_file():
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, destination / name)
    return destination


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if "__pycache__" not in p.parts}


def test_the_wheel_works_outside_the_checkout(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("BALANCE_FMU_", "PYTHON", "VIRTUAL_ENV"))}
    env["XDG_CACHE_HOME"] = str(tmp_path / "user-cache")

    source = _source_copy(tmp_path / "source")
    dist = tmp_path / "dist"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(source)], tmp_path, env
    )
    (wheel,) = dist.glob("balance_fmu-*.whl")

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, env)
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp_path, env).strip())  # fmt: skip
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([str(python), "-m", "pip", "install", "--no-deps", "-q", str(wheel)], tmp_path, env)
    installed = _files(site / "pipeline") | _files(site / "fmu") | _files(site / "analysis")

    work = tmp_path / "work"
    work.mkdir()
    imported = "import analysis, fmu, pipeline; print(analysis.__file__, fmu.__file__, pipeline.__file__)"
    where = _run([str(python), "-c", imported], work, env)
    assert all(Path(p).is_relative_to(site) for p in where.split()), where  # not the checkout

    # the installed command: the same help, so the same commands, as the module's, under its own name
    (command,) = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    script_help = _run([str(venv / "bin" / command), "--help"], work, env)
    module_help = _run([str(python), "-m", "pipeline", "--help"], work, env)
    assert script_help.startswith(f"usage: {command} "), script_help
    assert script_help == module_help.replace(MODULE_PROG, command), (script_help, module_help)

    _run([str(python), "-m", "fmu", "build", "--model", "BlockPerson", "--out", "build/fmu"], work, env)
    out = _run(
        [str(python), "-m", "pipeline", "simulate", "--experiment", "fsa_quick", "--out", "fsa"], work, env
    )
    summary = json.loads((work / "fsa" / "summary.json").read_text())
    assert summary["max_abs_ankle_angle_deg"] < 8.0, out  # the FSA design keeps the body off the stops
    assert (tmp_path / "user-cache" / "balance-fmu" / "fmu").is_dir()  # the extracted FMU's cache

    profile = (source / "pipeline" / "study" / "profiles" / "quick.toml").read_text()
    one_epoch = profile.replace("particles = 10", "particles = 4").replace("epochs = 10", "epochs = 1")
    assert one_epoch != profile
    (work / "one_epoch.toml").write_text(one_epoch)
    command = [str(python), "-m", "pipeline", "optimize", "--profile", "one_epoch.toml", "--stage", "tonic"]
    _run([*command, "--cluster", "local", "--workers", "2", "--out", "opt"], work, env)
    stage = json.loads((work / "opt" / "stage_tonic.json").read_text())
    assert stage["epochs"] == 1, stage
    # the profile's backend is the compiled loop, built from the packaged closed_loop.c into the user's cache
    assert any((tmp_path / "user-cache" / "balance-fmu" / "compiled").rglob("closed_loop.so"))

    # the commands wrote into the working folder and the user's cache, never into the install
    assert _files(site / "pipeline") | _files(site / "fmu") | _files(site / "analysis") == installed
