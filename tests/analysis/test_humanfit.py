"""The human-FRF fit (analysis.humanfit): its cost on constructed comparisons, its search box, the fitted
subject's experiment file, and a tiny fit end to end, resumed to the same result."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis import humanfit
from analysis.__main__ import main
from analysis.frf.curve import FRFCurve
from analysis.human import compare_with_human, load_human_frfs
from pipeline.study.balance import STUDY_PSO
from pipeline.study.experiment import load_experiment
from pipeline.study.profile import load_profile


def comparison(z_gain: float, z_phase: float, coherence: float) -> dict:
    human = load_human_frfs()["ec_hip_1deg"]
    gain = human.gain_mean * np.exp(z_gain * human.gain_sd / human.gain_mean)
    phase = np.radians(human.phase_mean_deg + z_phase * human.phase_sd_deg)
    curve = FRFCurve.from_arrays(
        "c", human.freq_hz, gain * np.exp(1j * phase), coherence=np.full(11, coherence)
    )
    return compare_with_human(curve, human)


@pytest.mark.parametrize(
    ("z_gain", "z_phase", "coherence", "cost"),
    [(0, 0, 1, 0), (1, 0, 1, 1), (1, -1, 1, 2), (2, 0, 0.5, 0.5 * 4 + 0.5 * 32), (0, 0, 0, 32)],
)
def test_the_band_cost_is_the_coherence_weighted_z_squared_and_an_incoherent_band_is_far(
    z_gain, z_phase, coherence, cost
):
    assert humanfit.band_cost(comparison(z_gain, z_phase, coherence)) == pytest.approx(cost)


def test_tonic_tension_costs_only_above_the_limit():
    assert humanfit.tonic_penalty({"cw": 9.9, "ccw": 0.0}) == 0
    assert humanfit.tonic_penalty({"cw": 12.0, "ccw": 14.0}) == pytest.approx((4 + 16) / 4)


def test_the_search_box_holds_every_free_parameter_and_the_network_unknowns():
    experiment = load_profile("paper").base_experiment
    start = humanfit.seed_values(experiment, dict(STUDY_PSO))
    problem = humanfit.fit_problem(experiment, start)
    assert problem.names[:17] == tuple(start)
    assert set(problem.names[17:]) == {u.name for u in humanfit.FITTED_UNKNOWNS}
    assert np.all(problem.lower <= problem.seed) and np.all(problem.seed <= problem.upper)
    i = problem.names.index("Kd.I_tonic")
    assert (problem.lower[i], problem.upper[i]) == pytest.approx((0.05 * 4.2, 2 * 4.2))
    free, unknowns = humanfit.split(problem.names, problem.seed)
    assert (
        free == start
        and unknowns["theta_gain_nA_per_deg"] == experiment.balance_design().theta_gain_nA_per_deg
    )


def test_the_fitted_subject_file_is_an_experiment_with_the_fitted_values(tmp_path):
    experiment = load_profile("quick").base_experiment
    path = tmp_path / "subject.toml"
    path.write_text(humanfit.subject_toml(experiment, {"theta_gain_nA_per_deg": 0.7, "tau_slow_ms": 50.0}))
    loaded = load_experiment(path)
    design = loaded.balance_design()
    assert (design.theta_gain_nA_per_deg, design.tau_slow_ms) == (0.7, 50.0)
    assert loaded.reading == experiment.reading and loaded.platform == experiment.platform
    assert loaded.plant_values() == experiment.plant_values()


def _fit(fmu, out, *extra):
    args = ["fit-human", "--profile", "quick", "--population", "3", "--cycles", "2", "--workers", "1"]
    return main([*args, "--fmu", str(fmu), *extra, "--out", str(out)])


def test_a_tiny_fit_writes_its_subject_and_a_resumed_fit_ends_where_an_uninterrupted_one_does(
    driven_plant_fmu, tmp_path
):
    straight, stopped = tmp_path / "straight", tmp_path / "stopped"
    assert _fit(driven_plant_fmu, straight, "--generations", "1") == 0
    assert _fit(driven_plant_fmu, stopped, "--generations", "0") == 0
    assert _fit(driven_plant_fmu, stopped, "--generations", "1", "--resume") == 0
    ours, theirs = (json.loads((d / "fit.json").read_text()) for d in (stopped, straight))
    assert ours["cost"] == theirs["cost"] and ours["free_parameters"] == theirs["free_parameters"]
    assert ours["evaluations"] == theirs["evaluations"] == 6
    assert set(ours["conditions"]) == {"prts80_0.5deg", "prts80_1deg"}
    assert json.loads((straight / "best_params.json").read_text()) == theirs["free_parameters"]
    assert load_experiment(straight / "fitted_subject.toml").design["theta_gain_nA_per_deg"] == pytest.approx(
        theirs["network_unknowns"]["theta_gain_nA_per_deg"]
    )
