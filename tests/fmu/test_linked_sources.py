"""Source FMUs linked into one program: the plant's and the SNS controller's shipped sources, each compiled
with its own FMI function prefix (fmu.build.FUNCTION_PREFIX), define no global symbol without that prefix,
link into one executable with a C driver (tests/c/linked_loop.c) and run the closed loop as the binary FMUs
do through fmpy."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu.build import FUNCTION_PREFIX, UNITY_FILE
from fmu.compile import HEADER_DIR
from fmu.runtime import LoadedFmu

REPO = Path(__file__).resolve().parents[2]
DRIVER = REPO / "tests" / "c" / "linked_loop.c"
#: the plant's variables the driver prints besides the controller's outputs
PROBES = ("body_angle", "ankle_angle", "tension_cw", "tension_ccw")
#: 1 s of closed loop at the controller's communication step
STEPS = 1000


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is not installed; this check needs it (Debian/Ubuntu: apt-get install {name})")
    return path


def _run(command: list[str]) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0, f"{' '.join(command)}\nexit status {result.returncode}\n{result.stderr}"
    return result


def _compile_sources(fmu: LoadedFmu, version: int, prefix: str, into: Path) -> Path:
    """The FMU's shipped sources compiled into an object with the function prefix `prefix`."""
    folder = into / fmu.path.stem
    with zipfile.ZipFile(fmu.path) as archive:
        archive.extractall(folder)
    sources = folder / "sources"
    obj = into / f"{fmu.path.stem}.o"
    # -O3, as the builder compiles the FMU's binary (fmu.compile), so that the results can agree to the bit
    _run(
        [_tool("gcc"), "-c", "-O3", "-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter"]
        + [f"-I{HEADER_DIR}", f"-I{sources}", f"-D{FUNCTION_PREFIX[version]}={prefix}"]
        + [str(sources / UNITY_FILE), "-o", str(obj)]
    )
    return obj


def _global_symbols(obj: Path) -> list[str]:
    listing = _run([_tool("nm"), "-g", "--defined-only", str(obj)]).stdout
    return [line.split()[-1] for line in listing.splitlines() if line.strip()]


def _connections(source: LoadedFmu, target: LoadedFmu) -> tuple[list[str], str]:
    """The target's inputs fed by the source's outputs of the same names, and the driver's "VR>VR,..." """
    names = [n for n in target.names("input") if n in source.names("output")]
    return names, ",".join(f"{source.vr[n]}>{target.vr[n]}" for n in names)


def _fmpy_loop(plant: LoadedFmu, controller: LoadedFmu, up: list[str], down: list[str], h: float):
    """The driver's loop through fmpy on the binary FMUs: the same calls in the same order."""
    version = plant.fmi_version
    p, c = plant.instantiate(name="plant"), controller.instantiate(name="controller")
    get = "getReal" if version == 2 else "getFloat64"
    set_ = "setReal" if version == 2 else "setFloat64"

    def read(fmu, instance, names):
        return list(getattr(instance, get)([fmu.vr[n] for n in names]))

    def write(fmu, instance, names, values):
        getattr(instance, set_)([fmu.vr[n] for n in names], values)

    for instance in (p, c):
        if version == 2:
            instance.setupExperiment(startTime=0.0)
            instance.enterInitializationMode()
        else:
            instance.enterInitializationMode(startTime=0.0)
    write(controller, c, up, read(plant, p, up))
    p.exitInitializationMode()
    c.exitInitializationMode()
    rows = []
    for k in range(STEPS + 1):
        t = k * h
        y, m = read(plant, p, up), read(controller, c, down)
        rows.append([t, *read(plant, p, PROBES), *m])
        if k == STEPS:
            break
        write(controller, c, up, y)
        write(plant, p, down, m)
        p.doStep(t, h)
        c.doStep(t, h)
    for instance in (p, c):
        instance.terminate()
        instance.freeInstance()
    return np.array(rows)


@pytest.mark.slow  # compiling both FMUs' sources at -O3: about 15 s
@pytest.mark.parametrize("version", [2, 3])
def test_plant_and_controller_sources_link_into_one_program(plant_fmus, controller_fmus, tmp_path, version):
    plant, controller = LoadedFmu(plant_fmus[version]), LoadedFmu(controller_fmus[version])
    prefixes = {}
    objects = []
    for fmu in (plant, controller):
        identifier = fmu.description.coSimulation.modelIdentifier
        prefixes[fmu] = f"{identifier}_"
        obj = _compile_sources(fmu, version, prefixes[fmu], tmp_path)
        # everything else has internal linkage, or takes the prefix: nothing left to clash with another FMU
        unprefixed = [s for s in _global_symbols(obj) if not s.startswith(prefixes[fmu])]
        assert not unprefixed, f"{fmu.path.name} defines global symbols without its prefix: {unprefixed}"
        objects.append(str(obj))
    up, up_vrs = _connections(plant, controller)
    down, down_vrs = _connections(controller, plant)
    assert up and sorted(down) == sorted(controller.names("output")), (up, down)

    driver = tmp_path / "linked_loop"
    _run(
        [_tool("gcc"), "-O3", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-DFMI_VERSION={version}"]
        + [f"-DPLANT_PREFIX={prefixes[plant]}", f"-DCONTROLLER_PREFIX={prefixes[controller]}"]
        + [f"-I{HEADER_DIR}", str(DRIVER), *objects, "-o", str(driver), "-lm", "-pthread"]
    )
    h = float(controller.description.defaultExperiment.stepSize)  # fmpy keeps the attribute's text
    assert h > 0
    output = _run(
        [str(driver), plant.guid, controller.guid, str(STEPS), repr(h), up_vrs, down_vrs]
        + [",".join(str(plant.vr[n]) for n in PROBES)]
    ).stdout
    linked = np.array([[float(v) for v in line.split(",")] for line in output.splitlines()])

    expected = _fmpy_loop(plant, controller, up, down, h)
    assert linked.shape == expected.shape == (STEPS + 1, 1 + len(PROBES) + len(down))
    columns = ["t", *PROBES, *down]
    for j, name in enumerate(columns):
        np.testing.assert_allclose(linked[:, j], expected[:, j], rtol=0, atol=1e-12, err_msg=name)
    # the loop is closed: the motor voltages and the body angle move (not a comparison of constants)
    body = columns.index("body_angle")
    assert np.ptp(linked[:, body]) > 1e-4, np.ptp(linked[:, body])
    for name in down:
        assert np.ptp(linked[:, columns.index(name)]) > 1e-3, name
