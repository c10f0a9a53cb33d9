"""The plant against a second engine: the block person built in OpenSim agrees with the FMU (short cases
of `python -m fmu crosscheck-opensim`, fmu/opensim_crosscheck.py; the full run's figures: docs/plant.md)."""

from __future__ import annotations

import json
import math

import pytest

from fmu.__main__ import main as fmu_main
from fmu.opensim_crosscheck import CASES, RESULT_JSON, RESULT_MD, compare_case

#: the agreement required of the body angle: below the FMU's own error at the study's tolerance (1e-6)
#: and communication step (1 ms), 3.5e-5 of the body angle's peak in docs/plant.md's accuracy table, that
#: is 2.8e-4° for a swing to the 8° stop. OpenSim and the FMU agreeing within it differ by less than the
#: integrator error the study already accepts; the cross-check's own error budget (the FMU at tolerance
#: 1e-12, OpenSim at accuracy 1e-9, the tensions splined from the FMU's samples) is one to two orders smaller.
ANGLE_BOUND_DEG = 1e-4
#: the short cases: each reaches a stop (the passive fall at 1.2 s, the alternating voltages at 0.6 s)
SHORT = {"passive_fall": 1.5, "voltages": 1.0}
#: lengths agree to the angle's agreement times the moment arm (0.05 m)
LENGTH_BOUND_M = math.radians(ANGLE_BOUND_DEG) * 0.05


@pytest.fixture(scope="module")
def short_results(plant_fmu):
    return {name: compare_case(plant_fmu, CASES[name], duration) for name, duration in SHORT.items()}


@pytest.mark.parametrize("name", list(SHORT))
def test_opensim_and_the_fmu_agree_on_the_body_angle(short_results, name):
    result = short_results[name]
    assert result["max_abs_body_angle_difference_deg"] < ANGLE_BOUND_DEG, result
    # the case moves: it reaches the stop at 8 degrees, where the stop law and the muscles' lengths act
    assert max(abs(a) for a in result["body_angle_range_deg"]) > 7.5, result
    assert result["max_abs_platform_angle_difference_deg"] < 1e-12  # both evaluate the same sine
    assert max(result["length_residual_m"].values()) < LENGTH_BOUND_M, result


def test_the_muscle_law_along_opensims_motion_reproduces_the_fmus_tension(short_results):
    # the tension the linear-Hill ODE gives along OpenSim's path lengths; its sensitivity to the motion is
    # the dashpot's b·d = 500 N per rad/s of ankle velocity, so an agreement of the angle within the bound
    # leaves tension differences of a few tenths of a newton at most
    for name, result in short_results.items():
        for muscle, residual in result["tension_residual_N"].items():
            assert residual < 0.1, (name, muscle, result)
    assert short_results["voltages"]["max_tension_N"]["muscle_cw"] > 1000  # the voltages drive the muscles


@pytest.mark.slow
@pytest.mark.parametrize(
    "change",
    [{"ankle_stop.stiffness": 1.001e5}, {"muscle_cw.moment_arm": 0.0501}, {"body.mass": 60.06}],
)
def test_the_comparison_sees_a_plant_that_differs_by_a_thousandth(plant_fmu, change):
    """The bound is tight enough to fail: a 0.1 % or 0.2 % change of one value in the OpenSim model alone
    moves the body angle beyond it (by 3.3e-4° to 1.9e-2°)."""
    result = compare_case(plant_fmu, CASES["passive_fall"], SHORT["passive_fall"], plant_changes=change)
    assert result["max_abs_body_angle_difference_deg"] > ANGLE_BOUND_DEG, (change, result)


def test_the_command_writes_the_comparison_and_refuses_to_overwrite(plant_fmu, tmp_path, capsys):
    args = ["crosscheck-opensim", "--fmu", str(plant_fmu), "--out", str(tmp_path), "--case", "passive_fall",
            "--duration", "0.2"]  # fmt: skip
    assert fmu_main(args) == 0
    written = json.loads((tmp_path / RESULT_JSON).read_text())
    assert [c["case"] for c in written["cases"]] == ["passive_fall"]
    assert written["cases"][0]["stop_time_s"] == 0.2
    assert "passive_fall" in (tmp_path / RESULT_MD).read_text()
    assert fmu_main(args) == 2
    assert "pass --force" in capsys.readouterr().err
    assert fmu_main([*args[:-2], "--duration", "0.2005", "--force"]) == 2
    assert "duration 0.2005 s" in capsys.readouterr().err
