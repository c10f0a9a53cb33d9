"""The optimizer comparison: its measures on known curves, and a small comparison run end to end (equal
budgets, seeds, reuse of a finished run, the files)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.comparison.run import _matches, compare, curves_band, evaluations_to_within, plan, verdict
from pipeline.optimize.run import run_optimization
from pipeline.study.profile import load_profile


def test_evaluations_to_within_one_percent_of_the_final_best():
    best = [10.0, 5.0, 2.02, 2.015, 2.0]  # 2.02 is within 1 % of 2.0: reached at epoch 2
    assert evaluations_to_within(best, 20) == 60
    assert evaluations_to_within([3.0, 3.0], 7) == 7  # already there at the first epoch
    assert evaluations_to_within([3.0, 2.0], 7) == 14


def test_the_band_holds_each_curve_between_its_epochs():
    a = {"evaluations": [10, 20, 30], "best_cost": [3.0, 2.0, 1.0]}
    b = {"evaluations": [7, 14, 21, 28], "best_cost": [4.0, 4.0, 0.5, 0.5]}
    x, (low, median, high) = curves_band([a, b])
    assert x.tolist() == [7, 10, 14, 20, 21, 28, 30]
    # at 7 only b has evaluated; at 21 a holds 2.0 (its value since 20), b is at 0.5
    assert np.isnan(low[0]) or low[0] == 4.0
    i = x.tolist().index(21)
    assert (low[i], high[i]) == (0.5, 2.0) and median[i] == pytest.approx(1.25)


def test_the_verdict_names_a_winner_only_where_the_test_finds_a_difference():
    def group(costs):
        return {"cost": {"median": float(np.median(costs)), "n": len(costs)}}

    summary = {
        "full": {"pso": group([1.0, 1.1]), "cmaes": group([1.0, 1.2]), "mann_whitney_p": 0.7},
        "0.25x": {"pso": group([1.0, 1.1]), "cmaes": group([2.0, 2.1]), "mann_whitney_p": 0.01},
    }
    text = verdict(summary)
    assert text.startswith("full budget: no difference detectable at 5 %")
    better = "0.25x budget: PSO (study variant) is better, by 49 % of the cost"
    assert f"{better} (median final cost 1.05 PSO, 2.05 CMA-ES" in text


def test_the_plan_gives_both_optimizers_the_same_seeds_and_budgets(tiny_profile):
    runs = plan(tiny_profile, seeds=3, fractions=[1.0, 0.5])
    assert len(runs) == 2 * 2 * 3
    for run in runs:
        assert run.profile.optimizer == run.optimizer and run.profile.pso.rng_seed == run.seed
        assert run.profile.pso.n_epochs == {1.0: 2, 0.5: 1}[run.fraction]
        config = run.profile.stage_config(3)
        evaluations = 4 * (run.profile.pso.n_epochs + 1)
        if run.optimizer == "cmaes":
            assert config.population_for(3) * (config.n_epochs + 1) <= evaluations


def test_a_finished_run_matches_from_another_checkout_and_not_with_other_settings(tiny_profile):
    run = plan(tiny_profile, seeds=1, fractions=[1.0])[0]
    written = json.loads(json.dumps(run.profile.to_dict()))
    result = {"profile": written, "stages": {"tonic": {}, "synapses": {}}}
    # the same run made in another checkout, by a profile with other comparison and replication sizes
    for section in (written, written["experiment"], written["base_experiment"]):
        section["source"] = "/elsewhere/" + str(section["source"]).lstrip("/")
    written["comparison"] = {"seeds": 9, "budgets": [0.5]}
    written["replication"] = dict(written["replication"], seeds=9)
    assert _matches(result, run.profile)
    written["pso"] = dict(written["pso"], w=written["pso"]["w"] + 0.1)
    assert not _matches(result, run.profile)
    assert not _matches({"profile": run.profile.to_dict(), "stages": {"tonic": {}}}, run.profile)


def test_a_comparison_reuses_a_finished_run_and_writes_its_files(plant_fmu, compiled_tiny_profile, tmp_path):
    first = load_profile(compiled_tiny_profile, seed=3)  # the plan's PSO run of seed 3 at the full budget
    finished = tmp_path / "finished"
    run_optimization(first, plant_fmu, finished, workers=1, progress=None)
    out = tmp_path / "compare"
    record = compare(
        compiled_tiny_profile, plant_fmu, out, workers=2, reuse=[finished], seeds=2, fractions=[1.0]
    )
    assert not (out / "runs" / "full" / "pso" / "seed_3").exists()  # reused, not run again
    assert (out / "runs" / "full" / "pso" / "seed_4" / "result.json").is_file()
    summary = record["summary"]["full"]
    assert summary["pso"]["seeds"] == summary["cmaes"]["seeds"] == [3, 4]
    assert summary["pso"]["runs"][0]["folder"] == str(finished)
    for optimizer in ("pso", "cmaes"):
        for values in summary[optimizer]["stages"].values():
            assert values["evaluations"] <= 12  # never more than the PSO's 4 x (2 + 1)
            assert values["evaluations_to_1_percent"]["max"] <= values["evaluations"]
    assert 0 <= summary["mann_whitney_p"] <= 1
    assert record["verdict"].startswith("full budget: ")
    for name in ("comparison.md", "convergence.png", "costs.png", "parameters.png"):
        assert (out / name).stat().st_size > 0
    assert json.loads((out / "comparison.json").read_text())["verdict"] == record["verdict"]
    # a second call finds every run finished and only measures again
    again = compare(
        compiled_tiny_profile, plant_fmu, out, workers=2, reuse=[finished], seeds=2, fractions=[1.0]
    )
    assert again["summary"]["full"]["cmaes"]["cost"] == summary["cmaes"]["cost"]
