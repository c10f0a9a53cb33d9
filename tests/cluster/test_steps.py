"""Every heavy step on Dask (docs/cluster.md): replicate's further seeds, compare-optimizers, screen, search
and the frequency analysis give on a Dask cluster the results they give on the local pool, bit for bit,
record where they ran, and refuse bad --cluster values as optimize does."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest

from analysis.__main__ import main as analysis_main
from pipeline.cli import main
from pipeline.run.cluster import CONNECT_TIMEOUT_S
from tests.cluster.conftest import REPO
from tests.common import assert_same_results

#: the product of each pipeline command, whose provenance says where its evaluations ran; replicate's and
#: compare-optimizers' by optimization folder
PRODUCTS = {
    "replicate": "scorecard.json",
    "compare-optimizers": "comparison.json",
    "screen": "sensitivity.json",
    "search": "search.json",
}


def _evaluations(command: str, out) -> list[dict]:
    evaluation = json.loads((out / PRODUCTS[command]).read_text())["provenance"]["evaluation"]
    return list(evaluation.values()) if command in ("replicate", "compare-optimizers") else [evaluation]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("command", "profile", "options"),
    [
        # one further seed under each of the two readings the profile compares: two optimizations
        ("replicate", "replication_profile", ["--more-seeds", "{folder}/seeds", "--seeds", "1"]),
        # PSO and CMA-ES once each (one CMA-ES generation needs the tiny profile's 4 x (2 + 1) evaluations)
        ("compare-optimizers", "compiled_tiny_profile", ["--seeds", "1", "--budgets", "1.0"]),
        ("screen", "replication_profile", []),
        ("search", "replication_profile", []),
    ],
)
def test_a_step_on_a_local_cluster_gives_the_local_pools_results(
    command, profile, options, plant_fmu, tmp_path, request
):
    profile = request.getfixturevalue(profile)
    for where, cluster in (("pool", []), ("dask", ["--cluster", "local"])):
        folder = tmp_path / where
        args = [command, "--profile", str(profile), "--fmu", str(plant_fmu), "--workers", "2"]
        args += [*cluster, *(o.format(folder=folder) for o in options), "--out", str(folder / "out")]
        assert main(args) == 0
    assert_same_results(tmp_path / "pool", tmp_path / "dask")
    assert {e["kind"] for e in _evaluations(command, tmp_path / "pool" / "out")} == {"processes"}
    for evaluation in _evaluations(command, tmp_path / "dask" / "out"):
        assert evaluation["kind"] == "dask" and evaluation["local"] and evaluation["workers"] == 2
        assert evaluation["scheduler"].startswith("tcp://127.0.0.1:")


@pytest.fixture()
def protocol_profile(tmp_path):
    """The quick profile's experiment at the search steps, and a protocol of two 80-state PRTS conditions
    (1 and 4 deg p-p, two 20 s cycles): three runs in two batches, the quiet stance in the first."""
    path = tmp_path / "protocol.toml"
    path.write_text(
        '[optimize]\nexperiment = "fsa_quick"\nbackend = "compiled"\ncommunication_step_ms = 2.0\n'
        "sns_step_ms = 1.0\n[analysis]\nstates = 80\namplitudes_deg = [1.0, 4.0]\ncycles = 2\n"
        "human_amplitudes_deg = []\n"
    )
    return path


def _frequency(profile, fmu, out, *options: str) -> list[str]:
    return ["frequency", "--profile", str(profile), "--fmu", str(fmu), *options, "--out", str(out)]


@pytest.mark.slow
def test_the_frequency_analysis_on_a_local_cluster_or_local_processes_gives_this_process_results(
    driven_plant_fmu, protocol_profile, tmp_path
):
    runs = {"here": [], "pool": ["--workers", "2"], "dask": ["--cluster", "local", "--workers", "2"]}
    for where, options in runs.items():
        assert analysis_main(_frequency(protocol_profile, driven_plant_fmu, tmp_path / where, *options)) == 0
    evaluations = {
        where: json.loads((tmp_path / where / "comparison.json").read_text())["provenance"]["evaluation"]
        for where in runs
    }
    assert evaluations["here"] == {"kind": "in-process", "workers": 1}
    assert evaluations["pool"] == {"kind": "processes", "workers": 2}
    assert evaluations["dask"]["kind"] == "dask" and evaluations["dask"]["workers"] == 2
    protocol = json.loads((tmp_path / "here" / "protocol.json").read_text())
    assert [c["label"] for c in protocol["conditions"]] == ["prts80_1deg", "prts80_4deg"]
    assert protocol["quiet_stance"]["duration_s"] == pytest.approx(40.0)
    for where in ("pool", "dask"):
        assert_same_results(tmp_path / "here", tmp_path / where)


@pytest.mark.slow
def test_the_frequency_analysis_on_a_scheduler_and_workers_started_by_hand(
    driven_plant_fmu, protocol_profile, tmp_path, dask_processes
):
    address = dask_processes(2)
    assert analysis_main(_frequency(protocol_profile, driven_plant_fmu, tmp_path / "here")) == 0
    # the command as a user runs it, in its own process, against the running cluster
    command = [sys.executable, "-m", "analysis"]
    command += _frequency(protocol_profile, driven_plant_fmu, tmp_path / "there", "--cluster", address)
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert_same_results(tmp_path / "here", tmp_path / "there")
    evaluation = json.loads((tmp_path / "there" / "comparison.json").read_text())["provenance"]["evaluation"]
    assert evaluation["scheduler"] == address and not evaluation["local"] and evaluation["workers"] == 2


@pytest.mark.slow
def test_the_fit_to_people_on_a_local_cluster_gives_the_fit_in_this_process(driven_plant_fmu, tmp_path):
    """A generation split over two Dask workers (chunks of candidates as lanes) against one chunk here:
    the same history, subject and costs (fit.json's provenance apart)."""
    args = ["fit-human", "--profile", "quick", "--population", "4", "--generations", "1", "--cycles", "2"]
    runs = {"here": ["--workers", "1"], "dask": ["--cluster", "local", "--workers", "2"]}
    for where, options in runs.items():
        assert (
            analysis_main([*args, *options, "--fmu", str(driven_plant_fmu), "--out", str(tmp_path / where)])
            == 0
        )
    fits = {where: json.loads((tmp_path / where / "fit.json").read_text()) for where in runs}
    assert fits["dask"]["provenance"]["evaluation"]["kind"] == "dask"
    for key in ("cost", "free_parameters", "design_values", "subject", "evaluations"):
        assert fits["here"][key] == fits["dask"][key], key
    assert (tmp_path / "here" / "history.csv").read_bytes() == (
        tmp_path / "dask" / "history.csv"
    ).read_bytes()


#: every command that takes --cluster, with the arguments it needs besides --cluster, --workers and --out
COMMANDS = {
    "optimize": (main, ["optimize", "--profile", "quick"]),
    "replicate": (main, ["replicate", "--profile", "quick", "--more-seeds", "{tmp}/seeds"]),
    "compare-optimizers": (main, ["compare-optimizers", "--profile", "quick"]),
    "screen": (main, ["screen", "--profile", "quick"]),
    "search": (main, ["search", "--profile", "quick"]),
    "frequency": (analysis_main, ["frequency", "--profile", "quick"]),
    "fit-human": (analysis_main, ["fit-human", "--profile", "quick"]),
}
BAD_VALUE = ("localhost:8786", None, "--cluster 'localhost:8786': expected 'local' or a scheduler address")
WORKERS = ("tcp://host:8786", "4", "--workers 4: the cluster at tcp://host:8786 has its own workers")


@pytest.mark.parametrize(("value", "workers", "message"), [BAD_VALUE, WORKERS])
@pytest.mark.parametrize("command", COMMANDS)
def test_bad_cluster_values_are_refused_by_every_command_before_it_runs(
    command, value, workers, message, tmp_path, capsys
):
    entry, args = COMMANDS[command]
    args = [a.format(tmp=tmp_path) for a in args] + ["--cluster", value, "--out", str(tmp_path / "out")]
    assert entry(args + (["--workers", workers] if workers else [])) == 2
    assert f"error: {message}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_bad_cluster_value_is_refused_by_the_step_runner_and_replicate_needs_more_seeds(tmp_path, capsys):
    step = ["step", "opt", "--profile", "quick", "--build", str(tmp_path / "build")]
    assert main([*step, "--cluster", BAD_VALUE[0]]) == 2
    assert f"error: {BAD_VALUE[2]}" in capsys.readouterr().err
    assert main(["replicate", "--profile", "quick", "--cluster", "local", "--out", str(tmp_path / "r")]) == 2
    assert "--cluster runs the further seeds' optimizations: it needs --more-seeds" in capsys.readouterr().err


@pytest.mark.slow
def test_an_unreachable_scheduler_is_named_by_a_step(plant_fmu, replication_profile, tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    args = ["screen", "--profile", str(replication_profile), "--fmu", str(plant_fmu), "--cluster", address]
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    message = f"error: cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S:g} s"
    assert message in capsys.readouterr().err
