"""Simulation results: model exchange vs co-simulation, the CVODES reference, a C importer, a rebuild."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fmu.accuracy import reference_case, simulate_reference_case
from fmu.compile import HEADER_DIR

REPO = Path(__file__).resolve().parents[2]
EXAMPLE_SIGNALS = {
    "PassiveFall": ["plant.body_angle", "plant.tension_cw", "plant.ankle_torque"],
    "PlatformOscillationMusclesOff": ["plant.body_angle", "plant.ankle_angle", "plant.tension_ccw"],
    "CoactivationHold": ["plant.tension_cw", "plant.tension_ccw"],
    "IsometricMuscle": ["muscle.tension"],
}


def _band_violation(actual, reference, rtol, atol_fraction):
    """Largest |a - r| / (atol + rtol |r|), with atol a fraction of the column's peak magnitude."""
    atol = atol_fraction * max(np.max(np.abs(reference)), 1e-300)
    return float(np.max(np.abs(actual - reference) / (atol + rtol * np.abs(reference))))


@pytest.mark.parametrize("example", sorted(EXAMPLE_SIGNALS))
def test_model_exchange_and_cosimulation_agree_on_the_examples(example_fmus, example):
    fmu = str(example_fmus[example])
    signals = EXAMPLE_SIGNALS[example]
    me = simulate_fmu(
        fmu, fmi_type="ModelExchange", relative_tolerance=1e-9, output_interval=0.01, output=signals
    )
    cs = simulate_fmu(
        fmu, fmi_type="CoSimulation", relative_tolerance=1e-9, output_interval=0.01, output=signals
    )
    assert len(me) == len(cs)
    for name in signals:
        # band: 1e-4 relative plus 1e-5 of the signal's peak (two different integrators at tolerance 1e-9;
        # the largest differences are at the impacts on the joint stop)
        assert _band_violation(cs[name], me[name], 1e-4, 1e-5) <= 1.0, name


def test_cosimulation_reproduces_the_shipped_cvodes_reference(plant_fmu):
    _, reference = reference_case()
    result = simulate_reference_case(plant_fmu, 1e-8)
    np.testing.assert_allclose(result["time"], reference["time"], atol=1e-12)
    for name in reference:
        if name != "time":
            # band: 1e-4 relative plus 1e-4 of the signal's peak (at tolerance 1e-8 the FMU is within 5e-5)
            assert _band_violation(result[name], reference[name], 1e-4, 1e-4) <= 1.0, name


def test_a_c_program_loads_and_steps_the_fmu_without_python(plant_fmu, tmp_path):
    driver = tmp_path / "fmu_driver"
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-std=c99",
            "-D_POSIX_C_SOURCE=200809L",
            f"-I{HEADER_DIR}",
            str(REPO / "tests" / "c" / "fmu_driver.c"),
            "-o",
            str(driver),
            "-ldl",
        ],
        check=True,
    )
    with zipfile.ZipFile(plant_fmu) as archive:
        archive.extract("binaries/linux64/BlockPerson.so", tmp_path)
    md = read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = ["body_angle", "tension_cw", "ankle_torque"]
    settings = [f"{vr['motor_v_cw']}=-52", f"{vr['motor_v_ccw']}=-56", f"{vr['platform.amplitude']}=0.03"]
    out = subprocess.run(
        [
            str(driver),
            str(tmp_path / "binaries/linux64/BlockPerson.so"),
            md.guid,
            "2.0",
            "0.01",
            ",".join(str(vr[n]) for n in names),
            *settings,
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    rows = np.array([[float(v) for v in line.split(",")] for line in out.stdout.splitlines()])
    expected = simulate_fmu(
        str(plant_fmu),
        fmi_type="CoSimulation",
        stop_time=2.0,
        output_interval=0.01,
        output=names,
        start_values={"motor_v_cw": -52, "motor_v_ccw": -56, "platform.amplitude": 0.03},
    )
    assert rows.shape == (len(expected), 1 + len(names))
    for i, name in enumerate(names):
        # same binary and steps; the importers compute communication points differently (k*h vs sums of h),
        # which moves the last bits only
        np.testing.assert_allclose(rows[:, i + 1], expected[name], rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_compile_rebuilds_a_working_binary_from_the_shipped_sources(plant_fmus, tmp_path, version):
    # FMI 2.0 lists the sources in modelDescription.xml, FMI 3.0 in sources/buildDescription.xml
    if shutil.which("cmake") is None:
        pytest.fail("cmake is needed to rebuild the FMU from its sources and is not on PATH")
    plant_fmu = plant_fmus[version]
    rebuilt = tmp_path / "BlockPerson.fmu"
    with zipfile.ZipFile(plant_fmu) as src, zipfile.ZipFile(rebuilt, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    subprocess.run(
        [sys.executable, "-m", "fmpy.cli", "compile", str(rebuilt)], check=True, capture_output=True
    )
    platform = {2: "linux64", 3: "x86_64-linux"}[version]
    with zipfile.ZipFile(rebuilt) as archive:
        assert f"binaries/{platform}/BlockPerson.so" in archive.namelist()
    options = dict(
        stop_time=3.0,
        output_interval=0.01,
        output=["body_angle", "tension_cw"],
        start_values={"motor_v_cw": -53.0},
    )
    ours = simulate_fmu(str(plant_fmu), **options)
    theirs = simulate_fmu(str(rebuilt), **options)
    for name in ("body_angle", "tension_cw"):
        # a different compiler invocation may reorder floating-point operations: agree to 1e-9 of the peak
        np.testing.assert_allclose(theirs[name], ours[name], rtol=0, atol=1e-9 * np.max(np.abs(ours[name])))
