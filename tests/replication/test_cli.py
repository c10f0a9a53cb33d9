"""The replication's commands on tiny workloads: replicate (with our PSO over two seeds), screen, search."""

import json
import math

import pytest

from pipeline.cli import main


@pytest.fixture()
def profile(replication_profile):
    return replication_profile


@pytest.mark.slow
def test_replicate_scores_every_claim_and_runs_the_further_seeds(plant_fmu, profile, tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(
        [
            "replicate",
            "--profile",
            str(profile),
            "--fmu",
            str(plant_fmu),
            "--more-seeds",
            str(tmp_path / "seeds"),
            "--workers",
            "1",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    card = json.loads((out / "scorecard.json").read_text())
    assert [c["id"] for c in card["claims"]] == [
        "passive_slumps",
        "fsa_erratic",
        "pso_tracks",
        "pso_coactivates",
        "pso_direction",
    ]
    assert card["passed"] == sum(c["passed"] for c in card["claims"])
    assert [c["id"] for c in card["held_out"]] == [
        "held_local_optimum",
        "held_no_chatter",
        "held_table2_directions",
        "held_table1_magnitudes",
        "held_operating_range",
    ]
    assert card["held_out_passed"] == sum(c["passed"] for c in card["held_out"])
    assert len(card["held_out"][0]["numbers"]["grid"]) == 12  # 4 factors x 3 tonic currents, each run
    assert all(math.isfinite(g["cost"]) for g in card["held_out"][0]["numbers"]["grid"])
    assert "Held-out rows" in (out / "scorecard.md").read_text()
    # in % of F_max, the muscles' cap (2300 N): a latched muscle reads 100 %, never more
    quiet = card["held_out"][-1]["numbers"]["quiet_tonic_tension_percent_fmax"]
    assert all(0 <= v <= 100 + 1e-9 for run in quiet.values() for v in run.values()), quiet
    # the profile's compare_readings scored beside it, each with its own PSO seeds
    table = json.loads((out / "readings.json").read_text())
    assert table["readings"] == ["default", "reconstruction_v1"]
    other = json.loads((out / "readings" / "reconstruction_v1" / "scorecard.json").read_text())
    assert other["reading"]["name"] == "reconstruction_v1" and other["seeds"]["n"] == 2
    assert {r["folder"] for r in other["seeds"]["runs"]} == {
        str(tmp_path / "seeds" / "reconstruction_v1" / f"seed_{k}") for k in (3, 4)
    }
    assert table["passed"] == {"default": card["passed"], "reconstruction_v1": other["passed"]}
    # the passive body slumps onto the stop under any reading
    assert card["claims"][0]["passed"]
    # two PSO seeds (3 and 4, from the profile's seed), each re-simulated, the best one judged
    assert card["seeds"]["n"] == 2 and {r["pso_seed"] for r in card["seeds"]["runs"]} == {3, 4}
    assert "best of 2 seeds" in card["claims"][-1]["value"]
    assert {r["parameter"] for r in card["identifiability"]} == set(card["seeds"]["runs"][0]["parameters"])
    # every unknown's value is recorded, plant values read from the FMU where the reading leaves them
    assert card["reading"]["values"]["moment_arm_m"] == pytest.approx(0.05)
    for name in ("passive", "study_hilts", "study_pso", "our_pso"):
        assert (out / "runs" / name / "trajectory.csv").is_file()
    assert (out / "fig3_replication.png").is_file() and (out / "scorecard.md").read_text().count("|") > 20
    assert "of 5 claims, " in capsys.readouterr().out
    # a folder optimized under another reading is refused, naming what differs
    with pytest.raises(ValueError, match="reading"):
        from pipeline.replication.run import replicate
        from pipeline.study.experiment import with_reading
        from pipeline.study.profile import load_profile

        other = with_reading(load_profile(profile).base_experiment, "reconstruction_v1")
        replicate(other, plant_fmu, [tmp_path / "seeds" / "seed_3"])


@pytest.mark.slow
def test_screen_ranks_every_unknown_and_estimates_sobol_indices(plant_fmu, profile, tmp_path):
    from pipeline.study.readings import UNKNOWNS

    out = tmp_path / "screen"
    assert (
        main(
            [
                "screen",
                "--profile",
                str(profile),
                "--fmu",
                str(plant_fmu),
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    result = json.loads((out / "sensitivity.json").read_text())
    k = len(UNKNOWNS)
    assert result["morris"]["evaluations"] == 2 * (k + 1)
    assert set(result["morris"]["indices"]["margin"]) == {u.name for u in UNKNOWNS}
    # Sobol' varies the most influential continuous unknowns: N (k + 2) points
    factors = result["sobol"]["factors"]
    assert len(factors) == 2 and all(not next(u for u in UNKNOWNS if u.name == f).is_choice for f in factors)
    assert result["sobol"]["evaluations"] == 4 * (2 + 2)
    assert "mu* margin" in (out / "sensitivity.md").read_text()


@pytest.mark.slow
def test_search_samples_and_refines(plant_fmu, profile, tmp_path):
    out = tmp_path / "search"
    assert (
        main(
            [
                "search",
                "--profile",
                str(profile),
                "--fmu",
                str(plant_fmu),
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    result = json.loads((out / "search.json").read_text())
    assert len(result["samples"]) == 4 and [r["step"] for r in result["refined"]] == ["landscape", "margin"]
    refined = result["refined"][0]
    # the swarm starts at the best sampled point (particle 0), so it never returns a worse one
    from pipeline.replication.evaluate import evaluate_point
    from pipeline.replication.search import CHOICE_UNKNOWNS, objective
    from pipeline.study.profile import load_profile

    start = evaluate_point(str(plant_fmu), load_profile(profile).experiment, refined["start"]["point"], True)
    assert refined["objective"] >= objective(start) - 1e-9
    assert all(refined["point"][u.name] == refined["start"]["point"][u.name] for u in CHOICE_UNKNOWNS)
    # the margin step starts at the best sampled point, the landscape step where the margin step ended
    margin_step = result["refined"][1]
    assert margin_step["start"]["measures"]["margin"] == max(
        s["measures"]["margin"] for s in result["samples"]
    )
    assert refined["start"]["point"] == margin_step["point"]
    assert margin_step["objective"] >= margin_step["start"]["measures"]["margin"] - 1e-9


def test_replicate_refuses_an_occupied_folder_unless_forced(plant_fmu, profile, tmp_path, capsys):
    out = tmp_path / "rep"
    args = ["replicate", "--profile", str(profile), "--fmu", str(plant_fmu), "--out", str(out)]
    assert main(args) == 0
    first = (out / "scorecard.json").read_text()
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"--out {out} already holds results" in err and "pass --force" in err
    assert (out / "scorecard.json").read_text() == first  # nothing was lost
    assert main([*args, "--force"]) == 0
