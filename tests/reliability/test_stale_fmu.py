"""A missing or stale plant FMU is never used silently: `simulate` and `optimize` refuse it on the default
path before anything runs, and make rebuilds it when its Modelica or builder sources change, and only then
(make and the FMU's digest take the sources from the one authority, fmu.sources). (The default
path is the project's build/fmu/BlockPerson.fmu; the tests point it to a working directory.)"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

import fmu.freshness
from fmu.freshness import BUILD_INFO, is_fresh
from fmu.sources import builder_sources, named_digest
from pipeline.cli import main

REPO = Path(__file__).resolve().parents[2]
SHORT = """
[experiment]
controller = "sns"
duration_s = 2.0
[cost]
window_start_s = 0.5
window_end_s = 2.0
"""


def stale_copy(fmu: Path, target: Path) -> Path:
    """The FMU with a build record whose source digest is not the current sources'."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as copy:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == BUILD_INFO:
                info = json.loads(data)
                info["source_digest"] = "0" * 64
                data = json.dumps(info).encode()
            copy.writestr(item, data)
    return target


DEFAULT_FMU = Path("build/fmu/BlockPerson.fmu")


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    """A working directory whose build/fmu/BlockPerson.fmu stands in for the project's default FMU."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(fmu.freshness, "DEFAULT_PLANT_FMU", tmp_path / DEFAULT_FMU)
    (tmp_path / "short.toml").write_text(SHORT)
    return tmp_path


COMMANDS = {
    "simulate": ["simulate", "--experiment", "short.toml", "--out", "run"],
    "optimize": ["optimize", "--profile", "quick", "--out", "run"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_stale_fmu_on_the_default_path_is_refused_before_anything_runs(plant_fmu, workdir, capsys, command):
    stale_copy(plant_fmu, workdir / DEFAULT_FMU)
    assert not is_fresh(workdir / DEFAULT_FMU)
    assert main(COMMANDS[command]) == 2
    assert f"{workdir / DEFAULT_FMU} is stale" in capsys.readouterr().err
    assert not (workdir / "run").exists()  # refused before any output (or simulation)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_missing_fmu_is_reported_with_how_to_build_it(workdir, capsys, command):
    assert main(COMMANDS[command]) == 2
    assert "does not exist; build it with `make fmu`" in capsys.readouterr().err
    assert not (workdir / "run").exists()


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_damaged_fmu_anywhere_is_refused_naming_it(plant_fmu, workdir, capsys, command):
    damaged = workdir / "elsewhere" / "damaged.fmu"
    damaged.parent.mkdir()
    damaged.write_bytes(plant_fmu.read_bytes()[:10000])  # e.g. a copy cut short
    assert main(COMMANDS[command] + ["--fmu", str(damaged)]) == 2
    assert f"{damaged} is not a usable FMU" in capsys.readouterr().err
    assert not (workdir / "run").exists()  # a failed command leaves nothing


def test_a_fresh_fmu_on_the_default_path_is_used(plant_fmu, workdir):
    (workdir / DEFAULT_FMU).parent.mkdir(parents=True)
    shutil.copyfile(plant_fmu, workdir / DEFAULT_FMU)
    assert main(COMMANDS["simulate"]) == 0
    assert (workdir / "run" / "summary.json").is_file()


def _make_dry_run(repo: Path, venv: Path, target: str = "build/fmu/BlockPerson.fmu") -> str:
    make = shutil.which("make")
    if make is None:
        pytest.fail("make is not installed; the build rules cannot be checked")
    # PY runs the sources authority that writes make's lists of prerequisites (even under -n)
    result = subprocess.run(
        [make, "-n", "-C", str(repo), f"VENV={venv}", f"PY={sys.executable}", target],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


@pytest.fixture()
def repo_copy(tmp_path):
    """A copy of the project whose FMUs are newer than every source, and an environment make considers
    set up; returns (repo, venv, time of the FMUs)."""
    repo = tmp_path / "repo"
    for part in ("fmu", "modelica", "pipeline", "analysis"):
        shutil.copytree(REPO / part, repo / part, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("Makefile", "pyproject.toml", "setup.py"):
        shutil.copy2(REPO / name, repo / name)
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    now = time.time()
    stamp = venv / ".installed-stamp"
    stamp.touch()
    os.utime(stamp, (now + 10, now + 10))
    for name in ("BlockPerson.fmu", "SNSController.fmu"):
        fmu = repo / "build" / "fmu" / name
        fmu.parent.mkdir(parents=True, exist_ok=True)
        fmu.touch()
        os.utime(fmu, (now + 20, now + 20))
    return repo, venv, now


#: edits to what an FMU is built from (True) and to files it is not built from (False)
PLANT_EDITS = [
    ("modelica/BalancePlant/Components/BlockBody.mo", True),
    ("fmu/c/fmu_core.c", True),
    ("fmu/causalize.py", True),
    ("fmu/compile.py", True),  # imported by fmu.build: its compiler flags shape the binary
    ("fmu/check.py", False),  # validates FMUs; fmu.build does not run it
    ("analysis/report.py", False),
    ("pipeline/optim/cmaes/strategy.py", False),
]


@pytest.mark.parametrize(("changed", "rebuilds"), PLANT_EDITS)
def test_make_rebuilds_the_fmu_when_and_only_when_its_sources_change(repo_copy, changed, rebuilds):
    repo, venv, now = repo_copy
    assert "fmu build" not in _make_dry_run(repo, venv)  # up to date
    os.utime(repo / changed, (now + 30, now + 30))
    planned = _make_dry_run(repo, venv)
    assert ("-m fmu build --model BlockPerson --force --out build/fmu" in planned) == rebuilds, planned


@pytest.mark.parametrize(
    ("changed", "rebuilds"),
    [
        ("pipeline/sns/model.py", True),
        ("pipeline/study/experiments/fsa.toml", True),  # the experiment it is built for
        ("fmu/c/sns_model.c", True),
        ("fmu/layout.py", True),
        ("analysis/report.py", False),
        ("pipeline/optim/cmaes/strategy.py", False),
        ("pipeline/study/profiles/quick.toml", False),
    ],
)
def test_make_rebuilds_the_controller_when_and_only_when_its_sources_change(repo_copy, changed, rebuilds):
    repo, venv, now = repo_copy
    target = "build/fmu/SNSController.fmu"
    assert "build-controller" not in _make_dry_run(repo, venv, target)
    os.utime(repo / changed, (now + 30, now + 30))
    assert ("-m pipeline build-controller" in _make_dry_run(repo, venv, target)) == rebuilds


def test_the_makefile_takes_its_prerequisites_from_the_sources_authority():
    """No superset of files found by name in the Makefile: make's lists come from fmu.sources."""
    text = (REPO / "Makefile").read_text()
    assert "$(shell find" not in text and "$(wildcard fmu" not in text
    assert "-m fmu sources --makefile" in text and "-m pipeline makefile --controller" in text


def _tree(tmp_path: Path) -> Path:
    root = tmp_path / "tree"
    for part in ("fmu", "modelica"):
        shutil.copytree(REPO / part, root / part, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _digest(root: Path) -> str:
    return named_digest(builder_sources(root / "modelica", root))


def test_the_fmu_digest_follows_the_builders_imports(tmp_path):
    """The digest an FMU records covers what fmu.build runs (found from its imports, not from a list),
    and not the fmu package's other modules."""
    root = _tree(tmp_path)
    names = {name for name, _ in builder_sources(root / "modelica", root)}
    assert {"fmu/build.py", "fmu/compile.py", "fmu/causalize.py", "fmu/c/fmu_core.c"} <= names
    assert "BalancePlant/Components/BlockBody.mo" in names
    assert not {"fmu/check.py", "fmu/accuracy.py", "fmu/__main__.py"} & names
    before = _digest(root)
    with (root / "fmu" / "check.py").open("a") as f:
        f.write("# an edit to a module the build does not run\n")
    assert _digest(root) == before
    with (root / "fmu" / "compile.py").open("a") as f:
        f.write("# an edit to a module the build runs\n")
    edited = _digest(root)
    assert edited != before
    # a module the builder starts to import joins the digest
    (root / "fmu" / "flags.py").write_text("EXTRA = ()\n")
    with (root / "fmu" / "build.py").open("a") as f:
        f.write("import fmu.flags  # noqa\n")
    assert "fmu/flags.py" in {name for name, _ in builder_sources(root / "modelica", root)}
    assert _digest(root) != edited


def test_the_fmu_digest_does_not_depend_on_where_the_project_lies(tmp_path):
    assert _digest(_tree(tmp_path / "a")) == _digest(_tree(tmp_path / "b"))
