"""The SNS as a human subject (analysis.subject) and its fit to people (analysis.humanfit): the cost on
constructed comparisons, the search box, a batch of subjects against each alone, the fitted subject's
experiment file, and a tiny fit end to end, resumed to the same result."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis import humanfit, subject
from analysis.__main__ import main
from analysis.frf.curve import FRFCurve
from analysis.human import compare_with_human, load_human_frfs
from pipeline.study.balance import HUMAN_FIT_OPTIONS, STUDY_PSO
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
    assert subject.band_cost(comparison(z_gain, z_phase, coherence)) == pytest.approx(cost)


def test_tonic_tension_costs_only_above_the_limit():
    assert subject.tonic_penalty({"cw": 9.9, "ccw": 0.0}) == 0
    assert subject.tonic_penalty({"cw": 12.0, "ccw": 14.0}) == pytest.approx((4 + 16) / 4)


def test_the_search_box_holds_every_free_parameter_the_network_unknowns_and_the_options():
    experiment = load_profile("paper").base_experiment
    start = humanfit.seed_values(experiment, dict(STUDY_PSO))
    problem = humanfit.fit_problem(experiment, start)
    assert problem.names[:17] == tuple(start)
    options = [p.name for params in humanfit.OPTION_PARAMETERS.values() for p in params]
    assert set(problem.names[17:]) == {u.name for u in humanfit.FITTED_UNKNOWNS} | set(options)
    assert "sum_bias_nA" in options and problem.context["options"] == list(HUMAN_FIT_OPTIONS)
    assert np.all(problem.lower <= problem.seed) and np.all(problem.seed <= problem.upper)
    i = problem.names.index("Kd.I_tonic")
    assert (problem.lower[i], problem.upper[i]) == pytest.approx((0.05 * 4.2, 2 * 4.2))
    # a structure the design has off starts mid-range: the delay within people's 0.1-0.15 s
    j = problem.names.index("transport_delay_ms")
    assert (problem.lower[j], problem.seed[j], problem.upper[j]) == (100.0, 125.0, 150.0)
    free, values = humanfit.split(problem.names, problem.seed)
    assert (
        free == start and values["theta_gain_nA_per_deg"] == experiment.balance_design().theta_gain_nA_per_deg
    )
    design = subject.subject_of(experiment, values).balance_design()
    assert design.structure == ("transport_delay", "slow_torque_feedback", "vestibular")


@pytest.mark.parametrize("option", HUMAN_FIT_OPTIONS)
def test_a_fit_without_an_option_leaves_its_values_at_the_designs(option):
    experiment = load_profile("paper").base_experiment
    start = humanfit.seed_values(experiment, dict(STUDY_PSO))
    others = tuple(o for o in HUMAN_FIT_OPTIONS if o != option)
    problem = humanfit.fit_problem(experiment, start, options=others)
    dropped = {p.name for p in humanfit.OPTION_PARAMETERS[option]}
    assert not dropped & set(problem.names) and problem.context["options"] == list(others)
    _, values = humanfit.split(problem.names, problem.seed)
    design = subject.subject_of(experiment, values).balance_design()
    assert option not in design.structure
    with pytest.raises(ValueError, match="unknown fit option"):
        humanfit.fit_problem(experiment, start, options=("vision",))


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
        theirs["design_values"]["theta_gain_nA_per_deg"]
    )
    assert theirs["options"] == list(HUMAN_FIT_OPTIONS)
    # the subject runs with its fitted structure: the fitted delay is in its experiment file
    assert load_experiment(
        straight / "fitted_subject.toml"
    ).balance_design().transport_delay_ms == pytest.approx(theirs["design_values"]["transport_delay_ms"])


def test_the_fitted_subject_is_scored_on_the_studys_sinusoid_out_of_sample(
    plant_fmu, driven_plant_fmu, tmp_path
):
    fit_dir = tmp_path / "fit"
    assert _fit(driven_plant_fmu, fit_dir, "--generations", "0") == 0
    out = tmp_path / "sinusoid"
    assert main(["score-subject", "--profile", "quick", "--subject", str(fit_dir), "--fmu", str(plant_fmu),
                 "--out", str(out)]) == 0  # fmt: skip
    scored = json.loads((out / "sinusoid.json").read_text())
    assert [c["id"] for c in scored["claims"]] == ["pso_tracks", "pso_coactivates"]
    fitted = json.loads((fit_dir / "fit.json").read_text())["design_values"]
    assert scored["experiment"]["design"]["transport_delay_ms"] == fitted["transport_delay_ms"]
    assert scored["experiment"]["platform"] == load_profile("quick").base_experiment.to_dict()["platform"]
    rms = scored["claims"][0]["numbers"]["rms_tracking_error_deg"]
    assert np.isfinite(rms) and scored["claims"][0]["passed"] == (
        rms <= 0.5 and 5 <= scored["claims"][0]["numbers"]["phase_lag_deg"] <= 40
    )


def test_the_ablation_table_counts_the_bands_each_option_buys_and_refuses_a_wrong_folder(tmp_path):
    from analysis.report_subject import ablation

    def fit(options, inside, cost):
        conditions = {
            label: {"both_inside_1sd": k, "both_inside": k + 1, "n_bands": 11}
            for label, k in zip(("prts80_0.5deg", "prts80_1deg"), inside, strict=True)
        }
        return {"options": list(options), "conditions": conditions, "cost": cost}

    full = fit(HUMAN_FIT_OPTIONS, (9, 7), 1.5)
    folders = {}
    for option, inside in zip(HUMAN_FIT_OPTIONS, ((3, 2), (8, 7), (6, 4), (9, 8)), strict=True):
        folders[option] = tmp_path / option
        folders[option].mkdir()
        others = [o for o in HUMAN_FIT_OPTIONS if o != option]
        (folders[option] / "fit.json").write_text(json.dumps(fit(others, inside, 3.0)))
    rows = ablation(full, folders)
    assert rows[0][:3] == ["all options", "9/11", "7/11"]
    assert [r[-1] for r in rows[1:]] == ["+11", "+1", "+6", "-1"]
    (folders["vestibular"] / "fit.json").write_text(json.dumps(full))
    with pytest.raises(ValueError, match="not a fit without vestibular"):
        ablation(full, folders)


def test_time_on_the_ankle_stop_costs_its_share_of_following_nothing():
    assert subject.on_stop_penalty({"a": 0.0, "b": 0.0}) == 0
    assert subject.on_stop_penalty({"a": 1.0, "b": 0.5}) == pytest.approx(0.75 * 2 * 4**2)


def test_a_subject_without_a_sense_of_angle_rests_on_the_stop_and_pays_for_it(driven_plant_fmu):
    """A leaning subject moves with the platform (gain 1, phase 0 at low frequencies), which people's
    responses resemble more than a swaying, falling one: the stop's share must show and cost. With almost
    no angle gain nothing holds the body up."""
    experiment = load_profile("quick").base_experiment
    experiment = subject.subject_of(experiment, {"theta_gain_nA_per_deg": 0.01})
    free = STUDY_PSO
    spec = subject.build_balance_network(experiment.balance_design())
    record = subject.run_subject(
        driven_plant_fmu, experiment, np.array([free[n] for n in spec.free_parameter_names()]), 2
    )
    prts = [share for run, share in record["on_stop_fraction"].items() if run.startswith("prts80")]
    assert min(prts) > 0.5
    bands = np.mean([subject.band_cost(c) for c in record["comparisons"].values()])
    tonic = subject.tonic_penalty(record["quiet_tonic_percent_fmax"])
    on_stop = subject.on_stop_penalty(record["on_stop_fraction"])
    assert record["cost"] == pytest.approx(bands + tonic + on_stop)


def test_subjects_run_side_by_side_get_bit_for_bit_the_record_each_gets_alone(driven_plant_fmu):
    """The fit runs a generation's candidates as lanes of one closed loop, each with its own design
    values (the structure's delay, gains and time constants) and free parameters: every number of a
    candidate's record must be the one it gets in a loop of its own, so the fit's result cannot depend on
    how the candidates were chunked over the workers."""
    experiment = load_profile("quick").base_experiment
    start = humanfit.seed_values(experiment, dict(STUDY_PSO))
    problem = humanfit.fit_problem(experiment, start)
    rng = np.random.default_rng(3)
    width = problem.upper - problem.lower
    X = [problem.seed, *(problem.lower + rng.uniform(0.3, 0.7, (2, problem.n_dims)) * width)]
    subjects = humanfit.candidates(experiment, problem.names, X)
    # the two random ones share a wiring (one loop, different delays and gains); the seed's reweighting
    # ratio of 1 needs no reweighting subnetwork (a loop of its own)
    assert subjects[1][0]["transport_delay_ms"] != subjects[2][0]["transport_delay_ms"]
    assert subjects[0][0]["reweighting_ratio"] == 1 > max(s[0]["reweighting_ratio"] for s in subjects[1:])
    together = subject.run_subjects(driven_plant_fmu, experiment, subjects, 2)
    for (values, free), record in zip(subjects, together, strict=True):
        alone = subject.run_subject(driven_plant_fmu, subject.subject_of(experiment, values), free, 2)
        assert json.dumps(record, sort_keys=True) == json.dumps(alone, sort_keys=True)
    assert len({r["cost"] for r in together}) == 3
