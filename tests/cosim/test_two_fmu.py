"""The master's two-FMU mode (plant FMU + SNS controller FMU) against the Python master (plant FMU + Python
SNS): the acceptance of issue "the whole study in any FMI tool" asks for 1e-6 deg and 1e-3 N over 60 s."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.cosim.controller_fmu import build_controller_fmu
from pipeline.cosim.two_fmu import TwoFmuClosedLoop
from pipeline.study.experiment import experiment_from_dict, load_experiment

ANGLE_TOL_DEG = 1e-6
TENSION_TOL_N = 1e-3


def test_two_fmus_give_the_python_masters_trajectories_over_60_s(
    plant_fmu, controller_fmu, study_designs, python_master_60s
):
    with TwoFmuClosedLoop(plant_fmu, controller_fmu, load_experiment("fsa"), len(study_designs)) as loop:
        got = loop.run(np.array(list(study_designs.values())))
    assert not any(got.failures)
    for i, (design, expected) in enumerate(python_master_60s.items()):
        run = got.run(i)
        np.testing.assert_array_equal(run["time_s"], expected["time_s"])
        assert len(run["time_s"]) == 6001
        for name, values in expected.items():
            tol = TENSION_TOL_N if name.endswith(("_N", "_Nm", "_mV")) else ANGLE_TOL_DEG
            np.testing.assert_allclose(run[name], values, rtol=0, atol=tol, err_msg=f"{design}: {name}")
        # measured: rounding only (numpy's and CasADi's orders of the same sums), 8.3e-12 deg over 60 s at the
        # default reading, whose high-gain products carry rounding further than the first reconstruction's
        assert np.max(np.abs(run["body_angle_deg"] - expected["body_angle_deg"])) < 1e-10
    # the two designs differ, so the comparison tells them apart
    assert np.max(np.abs(got.run(0)["body_angle_deg"] - got.run(1)["body_angle_deg"])) > 1e-3


def test_a_controller_built_for_another_design_is_refused(plant_fmu, tmp_path):
    other = experiment_from_dict({"design": {"sum_bias_nA": 4.0}}, "biased", "<test>")
    built = build_controller_fmu(other, tmp_path, plant_fmu)
    with pytest.raises(ValueError, match=r"differs from this experiment's in \['sum_bias_nA'\]"):
        TwoFmuClosedLoop(plant_fmu, built.path, load_experiment("fsa"))
    with TwoFmuClosedLoop(plant_fmu, built.path, other) as loop:  # its own experiment runs
        assert not any(loop.run().failures)


def test_a_plant_fmu_is_no_controller(plant_fmu):
    with pytest.raises(ValueError, match="has no build record of an SNS controller"):
        TwoFmuClosedLoop(plant_fmu, plant_fmu, load_experiment("fsa"))


def test_simulate_steps_the_controller_fmu(plant_fmu, controller_fmu, tmp_path):
    experiment = tmp_path / "short.toml"
    experiment.write_text(
        "[experiment]\nduration_s = 2.0\n[cost]\nwindow_start_s = 1.0\nwindow_end_s = 2.0\n"
    )
    args = ["simulate", "--experiment", str(experiment), "--fmu", str(plant_fmu)]
    assert main([*args, "--out", str(tmp_path / "python")]) == 0
    assert main([*args, "--controller-fmu", str(controller_fmu), "--out", str(tmp_path / "fmus")]) == 0
    python = json.loads((tmp_path / "python" / "summary.json").read_text())
    fmus = json.loads((tmp_path / "fmus" / "summary.json").read_text())
    assert fmus["cost"] == pytest.approx(python["cost"], rel=1e-9)
    assert fmus["provenance"]["inputs"]["controller_fmu"]


def test_a_network_with_the_human_structure_runs_alike_on_every_path(plant_fmu, tmp_path):
    """The delay chain, the slow torque path and the vestibular channel with reweighting (a fourth input,
    the plant's body angle): the Python master, the compiled loop and the controller FMU agree."""
    from pipeline.cosim.compiled import CompiledClosedLoop
    from pipeline.cosim.master import ClosedLoop

    structure = {
        "transport_delay_ms": 120.0,
        "slow_torque_tau_ms": 12000.0,
        "slow_torque_gain": 1.0,
        "vestibular_gain": 1.0,
        "reweighting_ratio": 0.3,
        "reweighting_tau_ms": 500.0,
        "theta_gain_nA_per_deg": 0.7,
    }
    base = load_experiment("fsa")
    x = experiment_from_dict(
        {
            "experiment": {"duration_s": 3.0},
            "cost": {"window_start_s": 1.0, "window_end_s": 3.0},
            "initial": {"body_angle_deg": 2.0},
            "design": structure,
        },
        "structured",
        "<test>",
    )
    built = build_controller_fmu(x, tmp_path, plant_fmu)
    with TwoFmuClosedLoop(plant_fmu, built.path, x) as loop:
        assert loop.controller_inputs == ("ankle_angle", "tension_cw", "tension_ccw", "body_angle")
        two = loop.run().run(0)
    with ClosedLoop(plant_fmu, x) as loop:
        python = loop.run().run(0)
    with CompiledClosedLoop(plant_fmu, x, 1) as loop:
        compiled = loop.run(np.atleast_2d(loop.network.spec.free_parameter_defaults())).run(0)
    assert np.ptp(python["body_angle_deg"]) > 0.1  # it moves: the comparison has teeth
    for other in (two, compiled):
        np.testing.assert_allclose(other["body_angle_deg"], python["body_angle_deg"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(other["tension_cw_N"], python["tension_cw_N"], rtol=0, atol=1e-6)
    assert base.design == {}  # the fsa experiment itself has none of it
