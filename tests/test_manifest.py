"""The pipeline's manifest: make reruns what an edited source or experiment feeds, each profile has its own
report, and a result's record of its inputs tells current from stale without make."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline import manifest
from pipeline.manifest import STEPS, Layout, inputs_digest, record_path, status, write_record
from pipeline.optimize.run import stage_sources

REPO = Path(__file__).resolve().parent.parent


def _paths(step_name: str) -> set[str]:
    return {str(p.relative_to(REPO)) for p in manifest.sources(step_name)}


def test_sources_follow_the_imports_of_each_step():
    fsa = _paths("fsa")
    # the cost, the network design, the experiments and the compiled loop's C feed a co-simulation
    for path in (
        "pipeline/study/cost.py",
        "pipeline/study/balance.py",
        "pipeline/study/experiments/fsa.toml",
        "pipeline/study/experiments/fsa_quick.toml",
        "pipeline/study/readings.toml",
        "pipeline/cosim/c/closed_loop.c",
        "pipeline/study/profile.py",
    ):
        assert path in fsa, path
    assert not any(p.startswith("analysis/") for p in fsa)  # the pipeline layer does not use analysis
    assert not any(
        p.startswith("pipeline/study/profiles/") for p in fsa
    )  # the run's profile is an input file
    frequency = _paths("analysis_pre")
    assert "analysis/peterka.py" in frequency
    assert any(p.startswith("analysis/data/") and p.endswith(".csv") for p in frequency)
    # the frequency analysis does not depend on the report, nor the report on the frequency analysis's code
    assert not {"analysis/report.py", "analysis/templates/report.html", "analysis/bench.py"} & frequency
    assert "analysis/__main__.py" in frequency  # the command line's own options
    # the wiring diagram is drawn from the network alone
    network = _paths("network")
    assert "pipeline/sns/diagram.py" in network and "pipeline/study/cost.py" not in network


def test_the_controller_and_the_optimization_have_their_own_sources():
    controller = {str(p.relative_to(REPO)) for p in manifest.controller_sources()}
    assert {
        "pipeline/sns/model.py",
        "pipeline/cosim/controller_fmu.py",
        "fmu/build.py",
        "fmu/c/sns_model.c",
    } <= (controller)
    assert "pipeline/study/experiments/fsa.toml" in controller  # the experiment it is built for
    assert not any(
        p.startswith(("analysis/", "pipeline/optim/", "pipeline/study/profiles/")) for p in controller
    )
    stage = {str(p.relative_to(REPO)) for p in stage_sources()}
    # a stage's identity covers the code that computes it, whichever command runs it ...
    assert {
        "pipeline/optim/pso/swarm.py",
        "pipeline/study/cost.py",
        "pipeline/cosim/c/closed_loop.c",
    } <= stage
    # ... and not the commands, the manifest or the analysis
    assert not {"pipeline/optimize/cli.py", "pipeline/manifest/__init__.py", "pipeline/cli.py"} & stage
    assert not any(p.startswith(("analysis/", "pipeline/study/profiles/")) for p in stage)


def _fake_complete_run(build: Path, profile: str) -> None:
    """Every FMU, step result and record of a run, newer than every source (as after a complete make)."""
    layout = Layout(build, profile)
    files = [build / "fmu" / f"{m}.fmu" for m in ("BlockPerson", "BlockPersonDrivenPlatform")]
    files += [manifest.folder(layout.run, s.name) / f for s in STEPS for f in s.files]
    future = time.time() + 3600
    for path in files:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("{}")
        os.utime(path, (future, future))


def _make_lines(build: Path, *extra: str, profile: str = "quick") -> list[str]:
    """The step commands `make -n pipeline` would run."""
    stamp = build / "environment-ready"
    stamp.touch()
    command = ["make", "-n", "pipeline", f"PROFILE={profile}", f"BUILD={build}", f"PY={sys.executable}"]
    done = subprocess.run(
        [*command, f"STAMP={stamp}", *extra], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return [line for line in done.stdout.splitlines() if " step " in line]


def _make(build: Path, *extra: str, profile: str = "quick") -> list[str]:
    """The steps `make -n pipeline` would run."""
    return [line.split(" step ")[1].split()[0] for line in _make_lines(build, *extra, profile=profile)]


@pytest.mark.parametrize(
    ("edited", "reruns", "keeps"),
    [
        ("pipeline/study/cost.py", {"fsa", "passive", "opt", "pso", "analysis_pre", "report"}, {"network"}),
        ("pipeline/study/balance.py", {"fsa", "opt", "network", "report"}, set()),
        ("pipeline/study/experiments/fsa.toml", {"fsa", "opt_coactivation", "replication", "report"}, set()),
        ("analysis/peterka.py", {"analysis_pre", "analysis_post", "report"}, {"fsa", "opt", "network"}),
        ("analysis/templates/report.html", {"report"}, {"analysis_pre", "fsa", "network"}),
        ("pipeline/study/profiles/quick.toml", {"fsa", "opt", "analysis_pre"}, {"network", "check"}),
        # files no simulation is computed from (the report reads the steps' states through the manifest)
        (
            "analysis/report.py",
            {"report"},
            {"fsa", "passive", "pso", "opt", "network", "check", "analysis_pre"},
        ),
        ("pipeline/manifest/__init__.py", {"report"}, {"fsa", "opt", "network", "check"}),
        ("pipeline/optim/cmaes/strategy.py", {"opt", "optimizers"}, {"network", "check"}),
    ],
)
def test_make_reruns_what_an_edited_file_feeds(tmp_path, edited, reruns, keeps):
    build = tmp_path / "build"
    _fake_complete_run(build, "quick")
    assert _make(build) == []  # a complete run is up to date
    steps = set(_make(build, f"--what-if={edited}"))  # as if `edited` had just changed
    assert reruns <= steps, (edited, steps)
    assert not keeps & steps, (edited, steps)


def test_each_profile_has_its_own_report(tmp_path):
    build = tmp_path / "build"
    _fake_complete_run(build, "quick")
    assert _make(build, profile="quick") == []
    assert "report" in _make(build, profile="paper")  # the quick run's report is not the paper run's
    assert Layout(build, "quick").target("report") == build / "pipeline" / "quick" / "report" / "index.html"
    report = manifest.step("report")
    assert "{run}/results.json" in report.commands[0]  # results.json beside the report, per profile


def test_a_record_tells_current_from_stale(tmp_path, monkeypatch):
    run = tmp_path / "run"
    inputs = {"fmu:plant": tmp_path / "plant.fmu", "profile": tmp_path / "p.toml", "step:opt": tmp_path / "r"}
    for path in inputs.values():
        path.write_text("one")
    source = tmp_path / "project" / "pipeline" / "cost.py"
    source.parent.mkdir(parents=True)
    source.write_text("WEIGHT = 1\n")
    monkeypatch.setattr(manifest, "PROJECT_ROOT", tmp_path / "project")
    monkeypatch.setattr(manifest, "sources", lambda name: (source,))

    assert status(run, "pso")[0] == "missing"
    target = manifest.target(run, "pso")
    target.parent.mkdir(parents=True)
    for name in manifest.step("pso").files:
        (target.parent / name).write_text("{}")
    assert status(run, "pso")[0] == "unrecorded"
    write_record(run, "pso", inputs_digest("pso", inputs))
    assert status(run, "pso") == ("current", "its inputs are those it was made from")

    inputs["step:opt"].write_text("two")  # an earlier step's result changed
    assert status(run, "pso") == ("stale", "changed: input step:opt")
    inputs["step:opt"].write_text("one")
    assert status(run, "pso")[0] == "current"
    source.write_text("WEIGHT = 2\n")  # the code changed
    assert status(run, "pso") == ("stale", "changed: source pipeline/cost.py")
    source.write_text("WEIGHT = 1\n")
    inputs["fmu:plant"].unlink()
    state, why = status(run, "pso")
    assert state == "stale" and str(inputs["fmu:plant"]) in why
    assert record_path(run, "pso").parent == target.parent  # the record lies beside the result
    inputs["fmu:plant"].write_text("one")
    assert status(run, "pso")[0] == "current"
    (target.parent / "trajectory.csv").unlink()  # a product deleted by hand
    assert status(run, "pso") == ("missing", f"{target.parent / 'trajectory.csv'} does not exist")


@pytest.mark.parametrize("damage", ["truncated", "not-a-record"])
def test_a_damaged_record_is_stale_naming_it(tmp_path, damage):
    run = tmp_path / "run"
    folder = manifest.folder(run, "network")
    folder.mkdir(parents=True)
    (folder / "network.svg").write_text("<svg/>")
    record = record_path(run, "network")
    record.write_text('{"files": {"x": ' if damage == "truncated" else "[1, 2]")
    state, why = status(run, "network")
    assert state == "stale" and str(record) in why


def test_the_status_of_a_copied_build_reads_the_copys_files(tmp_path, monkeypatch):
    source = tmp_path / "project" / "pipeline" / "cost.py"
    source.parent.mkdir(parents=True)
    source.write_text("WEIGHT = 1\n")
    monkeypatch.setattr(manifest, "PROJECT_ROOT", tmp_path / "project")
    monkeypatch.setattr(manifest, "sources", lambda name: (source,))
    original = Layout(tmp_path / "build", "quick")
    for path in original.input_files("pso").values():
        if path != original.profile_file:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("made")
    for name in manifest.step("pso").files:
        (original.folder("pso") / name).parent.mkdir(parents=True, exist_ok=True)
        (original.folder("pso") / name).write_text("{}")
    write_record(original.run, "pso", original.digest("pso"))
    shutil.copytree(original.build, tmp_path / "copy")
    copy = Layout(tmp_path / "copy", "quick")
    assert status(copy.run, "pso", copy.input_files("pso"))[0] == "current"
    copy.fmu("plant").write_text("another FMU")  # the copy's FMU, not the original's, is checked
    assert status(copy.run, "pso", copy.input_files("pso")) == ("stale", "changed: input fmu:plant")
    assert status(original.run, "pso", original.input_files("pso"))[0] == "current"
    copy.fmu("plant").unlink()
    state, why = status(copy.run, "pso", copy.input_files("pso"))
    assert state == "stale" and str(copy.fmu("plant")) in why


def test_a_step_records_every_file_of_the_steps_it_follows(tmp_path):
    """pso simulates opt's best_params.json: a hand-edited one must make pso stale."""
    files = Layout(tmp_path, "quick").input_files("pso")
    assert files["step:opt"].name == "result.json"
    assert (
        files["step:opt/best_params.json"]
        == manifest.folder(Layout(tmp_path, "quick").run, "opt") / "best_params.json"
    )


def test_make_reruns_a_step_whose_product_was_deleted(tmp_path):
    build = tmp_path / "build"
    _fake_complete_run(build, "quick")
    assert _make(build) == []
    (manifest.folder(Layout(build, "quick").run, "fsa") / "trajectory.csv").unlink()
    assert "fsa" in _make(build)


def test_a_step_records_its_inputs_and_status_reads_them(tmp_path):
    build = tmp_path / "build"
    command = [sys.executable, "-m", "pipeline"]
    done = subprocess.run(
        [*command, "step", "network", "--profile", "quick", "--build", str(build)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    run = Layout(build, "quick").run
    assert (run / "network.svg").stat().st_size > 0
    assert status(run, "network")[0] == "current"
    checked = subprocess.run(
        [*command, "status", "--profile", "quick", "--build", str(build), "--check"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert checked.returncode == 1  # the other steps are missing
    lines = dict(line.split(None, 1) for line in checked.stdout.splitlines())
    assert lines["network"].startswith("current") and lines["fsa"].startswith("missing")


def test_a_step_whose_inputs_only_changed_time_is_not_rerun(tmp_path):
    build = tmp_path / "build"
    command = [
        sys.executable,
        "-m",
        "pipeline",
        "step",
        "network",
        "--profile",
        "quick",
        "--build",
        str(build),
    ]

    def run():
        done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout

    assert "not rerun" not in run()
    diagram = Layout(build, "quick").run / "network.svg"
    before = diagram.read_bytes()
    os.utime(diagram, (1, 1))  # older than every input, as after a touch of a source
    assert "step network: its inputs' contents are those it was made from; not rerun" in run()
    assert diagram.read_bytes() == before and diagram.stat().st_mtime > 1e9
    assert status(Layout(build, "quick").run, "network")[0] == "current"


def test_an_unknown_step_is_named():
    with pytest.raises(manifest.ManifestError, match="no pipeline step 'fsa2'; the steps are check, passive"):
        manifest.step("fsa2")


def test_an_input_edited_while_its_step_runs_leaves_the_step_for_make_to_rerun(tmp_path, monkeypatch, capsys):
    from argparse import Namespace

    from pipeline.manifest import cli

    source = tmp_path / "project" / "pipeline" / "cost.py"
    source.parent.mkdir(parents=True)
    source.write_text("AMPLITUDE = 1.0\n")
    monkeypatch.setattr(manifest, "PROJECT_ROOT", tmp_path / "project")
    monkeypatch.setattr(manifest, "sources", lambda name: (source,))
    layout = Layout(tmp_path / "build", "quick")

    def run_while_the_input_is_edited(argv):
        layout.target("network").parent.mkdir(parents=True, exist_ok=True)
        layout.target("network").write_text("<svg/>")
        time.sleep(0.05)
        source.write_text("AMPLITUDE = 1.5\n")  # edited by hand while the step runs
        return subprocess.CompletedProcess(argv, 0)

    monkeypatch.setattr(cli.subprocess, "run", run_while_the_input_is_edited)
    assert cli._step(Namespace(name="network", build=layout.build, profile="quick", cluster=None)) == 0
    assert "changed while it ran (changed: source pipeline/cost.py)" in capsys.readouterr().err
    assert status(layout.run, "network", layout.input_files("network"))[0] == "stale"
    assert layout.target("network").stat().st_mtime < source.stat().st_mtime  # so make runs it again


#: the steps whose commands run their work on Dask with --cluster (docs/cluster.md)
CLUSTER_STEPS = {
    "analysis_pre", "opt_tonic", "opt", "opt_coactivation", "analysis_post", "analysis_study", "fit_human",
    *manifest.ABLATION_STEPS.values(), "analysis_fitted", "replication", "optimizers", "screening",
}  # fmt: skip


def test_the_steps_that_take_a_cluster_are_those_whose_commands_take_it():
    from analysis.__main__ import build_parser as analysis_parser
    from pipeline.cli import build_parser as pipeline_parser

    commands = {}
    for module, parser in (("pipeline", pipeline_parser()), ("analysis", analysis_parser())):
        (choices,) = (a.choices for a in parser._actions if a.choices and isinstance(a.choices, dict))
        for name, sub in choices.items():
            commands[module, name] = any("--cluster" in a.option_strings for a in sub._actions)
    for s in STEPS:
        for command in s.commands:
            takes = commands.get((s.module, command[0]), False)  # fmu's commands take none
            assert takes == s.cluster, (s.name, command[0])
    assert {s.name for s in STEPS if s.cluster} == CLUSTER_STEPS


def test_a_cluster_reaches_the_commands_of_the_steps_that_take_it_and_not_their_digest(tmp_path):
    layout = Layout(tmp_path, "quick")
    address = "tcp://10.0.0.5:8786"
    for s in STEPS:
        expected = [[*argv, "--cluster", address] if s.cluster else argv for argv in layout.argv(s.name)]
        assert layout.argv(s.name, address) == expected, s.name


def test_make_passes_its_cluster_to_every_step_and_a_cluster_leaves_results_current(tmp_path, capsys):
    from argparse import Namespace

    from pipeline.manifest import cli

    build = tmp_path / "build"
    _fake_complete_run(build, "quick")
    assert _make(build, "CLUSTER=local") == []  # where the steps would run changes nothing that is done
    lines = _make_lines(build, "CLUSTER=tcp://10.0.0.5:8786", "--what-if=analysis/peterka.py")
    assert {line.split(" step ")[1].split()[0] for line in lines} >= {"analysis_pre", "report"}
    assert all(line.endswith(" --cluster tcp://10.0.0.5:8786") for line in lines), lines
    assert all(" --cluster " not in line for line in _make_lines(build, "--what-if=analysis/peterka.py"))
    # a result made here is current for a run on a cluster: the step is not rerun, nothing is contacted
    layout = Layout(build, "quick")
    write_record(layout.run, "analysis_pre", layout.digest("analysis_pre"))
    args = Namespace(name="analysis_pre", profile="quick", build=build, cluster="tcp://127.0.0.1:1")
    assert cli._step(args) == 0
    assert "step analysis_pre: its inputs' contents are those it was made from; not rerun" in (
        capsys.readouterr().out
    )
