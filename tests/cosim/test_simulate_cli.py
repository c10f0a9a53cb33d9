"""`python -m pipeline simulate`: files written, bad input refused with a clear message."""

from __future__ import annotations

import csv
import json

import pytest

from pipeline.cli import main
from pipeline.cosim.master import TRAJECTORY_COLUMNS

SHORT = """
[experiment]
controller = "sns"
duration_s = 4.0
[cost]
window_start_s = 1.0
window_end_s = 4.0
"""


def simulate(*args) -> int:
    """`python -m pipeline simulate ARGS`, in this process; the exit status."""
    return main(["simulate", *map(str, args)])


def test_simulate_writes_trajectory_summary_and_figures(plant_fmu, tmp_path):
    exp = tmp_path / "short.toml"
    exp.write_text(SHORT)
    out = tmp_path / "run"
    assert simulate("--experiment", str(exp), "--fmu", str(plant_fmu), "--out", str(out)) == 0
    with (out / "trajectory.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == TRAJECTORY_COLUMNS
    assert len(rows) == 1 + 401 and float(rows[-1][0]) == pytest.approx(4.0)
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "e_angles",
        "e_tensions",
        "e_rough",
        "cost",
        "rms_tracking_error_deg",
        "phase_lag_deg",
        "coactivation_index",
        "parameters",
        "provenance",
        "fmu_guid",
    ):
        assert key in summary
    assert summary["cost"] == pytest.approx(summary["e_angles"] + summary["e_tensions"] + summary["e_rough"])
    assert set(summary["parameters"]) >= {"Kp.I_tonic", "Kd_exc.g_max", "Kt_hyp.E_s"}
    assert summary["provenance"]["inputs"]["fmu"]["sha256"]
    for name in ("orientation.png", "orientation.svg", "tensions.png", "tensions.svg"):
        assert (out / name).stat().st_size > 1000

    # the written parameters run again through --params and give the same cost
    params = tmp_path / "params.json"
    params.write_text(json.dumps(summary["parameters"]))
    again = tmp_path / "again"
    assert (
        simulate(
            "--experiment", str(exp), "--fmu", str(plant_fmu), "--params", str(params), "--out", str(again)
        )
        == 0
    )
    assert json.loads((again / "summary.json").read_text())["cost"] == summary["cost"]


def test_bad_inputs_exit_with_a_message(plant_fmu, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[experiment]\nduraton_s = 4.0\n")
    assert simulate("--experiment", str(bad), "--fmu", str(plant_fmu), "--out", str(tmp_path / "x")) == 2
    assert "unknown key(s) ['duraton_s'] in [experiment]" in capsys.readouterr().err
    params = tmp_path / "params.json"
    params.write_text(json.dumps({"Kp.I_tonic": 1.0}))
    exp = tmp_path / "short.toml"
    exp.write_text(SHORT)
    assert (
        simulate(
            "--experiment",
            str(exp),
            "--fmu",
            str(plant_fmu),
            "--params",
            str(params),
            "--out",
            str(tmp_path / "y"),
        )
        == 2
    )
    assert "missing" in capsys.readouterr().err
    assert simulate("--experiment", "fsa", "--fmu", str(tmp_path / "none.fmu"), "--out", str(tmp_path)) == 2
    assert "does not exist" in capsys.readouterr().err
