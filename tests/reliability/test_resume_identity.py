"""--resume continues only what belongs to this run: every finished stage and checkpoint carries the
identity of what determined it (profile settings, experiment, cost, seed, FMU GUID and hash, the sources'
digest), and a mismatch is refused naming what differs, instead of relabelling an old result."""

from __future__ import annotations

import json

import pytest

from pipeline.cli import main


@pytest.fixture()
def finished(plant_fmu, tiny_profile, tmp_path):
    """A finished two-stage run of the tiny profile (seed 3) and the arguments that made it."""
    out = tmp_path / "opt"
    args = ["optimize", "--profile", str(tiny_profile), "--workers", "1", "--fmu", str(plant_fmu)]
    assert main(args + ["--out", str(out)]) == 0
    return out, args


def resume(args, out, *extra) -> int:
    return main(args + ["--out", str(out), "--resume", *extra])


def test_a_matching_resume_reuses_the_finished_stages(finished):
    out, args = finished
    before = (out / "result.json").read_text()
    assert resume(args, out) == 0
    after = json.loads((out / "result.json").read_text())
    assert after["stages"] == json.loads(before)["stages"]  # nothing re-run (wall times included)


def test_resume_with_another_seed_is_refused_naming_it(finished, capsys):
    out, args = finished
    before = (out / "result.json").read_text()
    assert resume(args, out, "--seed", "4") == 2
    err = capsys.readouterr().err
    assert f"{out / 'stage_tonic.json'} belongs to a different run" in err
    assert "rng_seed: finished stage 3, now 4" in err
    assert (out / "result.json").read_text() == before  # not relabelled


def test_resume_with_another_cost_is_refused_naming_it(finished, capsys):
    out, args = finished
    assert resume(args, out, "--cost", "coactivation") == 2
    err = capsys.readouterr().err
    assert "context.cost: finished stage 'study', now 'coactivation'" in err
    assert json.loads((out / "result.json").read_text())["profile"]["cost"] == "study"


def test_resume_after_a_profile_edit_is_refused_naming_the_setting(finished, tiny_profile, capsys):
    out, args = finished
    tiny_profile.write_text(tiny_profile.read_text().replace('variant = "study"', 'variant = "standard"'))
    assert resume(args, out) == 2
    assert "variant: finished stage 'study', now 'standard'" in capsys.readouterr().err


def test_a_half_finished_run_resumed_with_other_settings_does_not_mix_them(
    plant_fmu, tiny_profile, tmp_path, capsys
):
    out = tmp_path / "half"
    args = ["optimize", "--profile", str(tiny_profile), "--workers", "1", "--fmu", str(plant_fmu)]
    assert main(args + ["--stage", "tonic", "--out", str(out)]) == 0  # stage 1 done, stage 2 not started
    assert main(args + ["--stage", "synapses", "--seed", "9", "--resume", "--out", str(out)]) == 2
    assert "stage_tonic.json belongs to a different run" in capsys.readouterr().err
    assert not (out / "stage_synapses.json").exists()


def test_a_run_of_other_sources_is_refused(finished, monkeypatch, capsys):
    out, args = finished
    for stage in ("tonic", "synapses"):  # from the checkpoints alone, too
        (out / f"stage_{stage}.json").unlink()
    monkeypatch.setattr("pipeline.optimize.run.stage_sources_digest", lambda: "0" * 64)
    assert resume(args, out) == 2
    err = capsys.readouterr().err
    assert "checkpoint_tonic.json' belongs to a different run" in err and "context.sources" in err


def _edit_best_value(path):
    record = json.loads(path.read_text())
    record["best_full"]["Kp.I_tonic"] = 2.0  # by hand; the seal is left as it was
    path.write_text(json.dumps(record, indent=2))


@pytest.mark.parametrize(
    ("damage", "said"),
    [
        (
            lambda out: _edit_best_value(out / "stage_tonic.json"),
            "stage_tonic.json was modified after it was written",
        ),
        (
            lambda out: (out / "history_tonic.csv").open("a").write("garbage,line\n"),
            "history_tonic.csv is missing or was modified",
        ),
        (lambda out: (out / "history_tonic.csv").unlink(), "history_tonic.csv is missing or was modified"),
    ],
    ids=["edited-stage-record", "garbage-in-history", "history-removed"],
)
def test_a_hand_edited_finished_stage_is_not_resumed(finished, capsys, damage, said):
    out, args = finished
    before = (out / "result.json").read_text()
    damage(out)
    assert resume(args, out) == 2
    err = capsys.readouterr().err
    assert said in err and "start afresh with --force" in err
    assert (out / "result.json").read_text() == before  # the edit never reaches the result
