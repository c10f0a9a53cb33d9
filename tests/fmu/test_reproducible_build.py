"""Reproducible FMUs (issue 28, item 4): no absolute path in any FMU, and the controller FMU built from two
copies of the sources in two folders (a checkout elsewhere), with the experiment file in two folders, has the
same GUID and the same archive, byte for byte."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pipeline.cosim.controller_fmu import portable_file

REPO = Path(__file__).resolve().parents[2]
#: an absolute POSIX path of this machine's kind, in text or in a binary
ABSOLUTE_PATH = re.compile(rb"(?<![\w.:/])/(?:work|tmp|home|root|usr|opt|var|srv|mnt)/[\w.\-/]+")


def absolute_paths(fmu: Path) -> dict[str, list[bytes]]:
    """Every absolute path found in the FMU's members (the unpacked archive, binaries included)."""
    found = {}
    with zipfile.ZipFile(fmu) as archive:
        for name in archive.namelist():
            hits = ABSOLUTE_PATH.findall(archive.read(name))
            if hits:
                found[name] = sorted(set(hits))
    return found


def test_the_path_finder_has_teeth(tmp_path):
    fmu = tmp_path / "x.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("resources/build-info.json", json.dumps({"source": str(tmp_path / "fsa.toml")}))
        archive.writestr("binaries/linux64/x.so", b"\0\x7fELF\0/usr/lib/gcc\0")
        archive.writestr("modelDescription.xml", b'<a unit="m/s" b="1/mV" c="N.m/rad"/>')
    assert set(absolute_paths(fmu)) == {"resources/build-info.json", "binaries/linux64/x.so"}


def test_no_fmu_holds_an_absolute_path(plant_fmus, driven_plant_fmus, controller_fmus):
    for fmu in [*plant_fmus.values(), *driven_plant_fmus.values(), *controller_fmus.values()]:
        assert absolute_paths(fmu) == {}, fmu


def _checkout_copy(folder: Path) -> Path:
    """What the controller build uses (its packages, the Modelica library the plant's freshness is checked
    against, the project file that marks a checkout), copied to `folder`: a second checkout."""
    folder.mkdir(parents=True)
    for package in ("fmu", "pipeline", "modelica"):
        shutil.copytree(REPO / package, folder / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copyfile(REPO / "pyproject.toml", folder / "pyproject.toml")
    return folder


def _build(checkout: Path, experiment: Path, plant: Path, out: Path, fmi: int) -> Path:
    env = {**os.environ, "PYTHONPATH": str(checkout), "PYTHONDONTWRITEBYTECODE": "1"}
    command = [sys.executable, "-m", "pipeline", "build-controller", "--experiment", str(experiment)]
    command += ["--plant", str(plant), "--fmi", str(fmi), "--out", str(out)]
    result = subprocess.run(command, cwd=checkout, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    # the copy, not the worktree, was imported
    assert (
        str(checkout)
        in subprocess.run(
            [sys.executable, "-c", "import pipeline; print(pipeline.__file__)"],
            cwd=checkout,
            env=env,
            capture_output=True,
            text=True,
        ).stdout
    )
    return out / "SNSController.fmu"


def _members(fmu: Path) -> dict[str, str]:
    with zipfile.ZipFile(fmu) as archive:
        return {n: hashlib.sha256(archive.read(n)).hexdigest() for n in archive.namelist()}


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_controller_built_in_two_folders_is_the_same_fmu(plant_fmu, tmp_path, fmi):
    builds = []
    for side in ("a", "b"):
        checkout = _checkout_copy(tmp_path / side / "checkout")
        # the built-in experiment, from each checkout's own copy, and a user's file in a folder of its own
        for experiment in (
            checkout / "pipeline/study/experiments/fsa.toml",
            tmp_path / side / "mine" / "mine.toml",
        ):
            if not experiment.exists():
                experiment.parent.mkdir(parents=True)
                shutil.copyfile(REPO / "pipeline/study/experiments/fsa_quick.toml", experiment)
            builds.append(_build(checkout, experiment, plant_fmu, tmp_path / side / experiment.stem, fmi))
    a_builtin, a_mine, b_builtin, b_mine = builds
    for a, b in ((a_builtin, b_builtin), (a_mine, b_mine)):
        guid = {f: json.loads(zipfile.ZipFile(f).read("resources/build-info.json"))["guid"] for f in (a, b)}
        assert guid[a] == guid[b]
        assert _members(a) == _members(b)  # the binary and every other member
        assert a.read_bytes() == b.read_bytes()  # and the archive itself
        assert absolute_paths(a) == {}
    # teeth: another experiment is another FMU
    assert _members(a_builtin) != _members(a_mine)
    record = json.loads(zipfile.ZipFile(a_builtin).read("resources/build-info.json"))
    assert record["experiment"]["source"]["file"] == "pipeline/study/experiments/fsa.toml"
    record = json.loads(zipfile.ZipFile(a_mine).read("resources/build-info.json"))
    assert record["experiment"]["source"]["file"] == "mine.toml"


def test_a_portable_file_is_its_name_and_content(tmp_path):
    one, two = tmp_path / "1" / "x.toml", tmp_path / "2" / "x.toml"
    for f, text in ((one, "a"), (two, "a")):
        f.parent.mkdir()
        f.write_text(text)
    assert (
        portable_file(one)
        == portable_file(two)
        == {
            "file": "x.toml",
            "sha256": hashlib.sha256(b"a").hexdigest(),
        }
    )
    two.write_text("b")
    assert portable_file(one) != portable_file(two)
    assert portable_file("<defaults>") == "<defaults>" and portable_file(None) is None
    with pytest.raises(ValueError, match=str(tmp_path / "gone.toml")):
        portable_file(tmp_path / "gone.toml")
