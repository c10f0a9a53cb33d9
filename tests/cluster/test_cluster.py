"""PSO evaluations on Dask: the same results as the local pool, a lost worker's batch re-run, the FMU
checked on the worker, a local cluster on the loopback interface only, bad cluster values refused."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import psutil
import pytest
from distributed.security import Security

from pipeline.cli import main
from pipeline.optimize.run import run_optimization
from pipeline.optimize.swarm_evaluator import SwarmEvaluator, evaluate_chunk
from pipeline.run.cluster import (
    CONNECT_TIMEOUT_S,
    ClusterError,
    DaskCluster,
    ShippedFmu,
    check_cluster,
    run_on_worker,
)
from pipeline.run.provenance import file_sha256
from pipeline.study.experiment import load_experiment
from pipeline.study.profile import load_profile
from tests.cluster.conftest import scheduler_address
from tests.cluster.plugins import ExitDuringBatch
from tests.common import assert_same_results

pytestmark = pytest.mark.slow  # Dask clusters: make test runs it, make test-fast leaves it out

REPO = Path(__file__).resolve().parents[2]


def _swarm(fmu: Path, n: int) -> np.ndarray:
    """n free-parameter vectors within 10 % of the FSA design (its first one is the design itself)."""
    from pipeline.cosim.master import ClosedLoop

    with ClosedLoop(fmu, load_experiment("fsa_quick"), 1) as probe:
        seed = probe.network.spec.free_parameter_defaults()
    X = seed * (1 + 0.1 * np.random.default_rng(5).uniform(-1, 1, (n, seed.size)))
    X[0] = seed
    return X


def _optimize(fmu: Path, out: Path, *options: str, env=None) -> None:
    """`python -m pipeline optimize OPTIONS --fmu FMU --out OUT` in a new process; it must succeed."""
    command = [sys.executable, "-m", "pipeline", "optimize", *options, "--fmu", str(fmu), "--out", str(out)]
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr


@pytest.mark.slow
def test_quick_profile_on_a_two_worker_local_cluster_equals_the_local_pool(plant_fmu, tmp_path):
    run_optimization(load_profile("quick"), plant_fmu, tmp_path / "pool", workers=2, progress=None)
    out = tmp_path / "dask"
    _optimize(plant_fmu, out, "--profile", "quick", "--cluster", "local", "--workers", "2")
    assert_same_results(tmp_path / "pool", out)
    evaluation = json.loads((out / "result.json").read_text())["provenance"]["evaluation"]
    assert evaluation["kind"] == "dask" and evaluation["local"] and evaluation["workers"] == 2
    assert evaluation["scheduler"].startswith("tcp://127.0.0.1:")
    assert evaluation["fmu_sha256"] == file_sha256(plant_fmu)


@pytest.mark.slow
def test_a_worker_lost_mid_batch_is_replaced_and_the_run_ends_with_the_same_result(
    plant_fmu, tiny_profile, tmp_path, local_cluster
):
    profile = load_profile(tiny_profile)
    run_optimization(profile, plant_fmu, tmp_path / "ref", stages=("tonic",), workers=1, progress=None)
    cluster, client = local_cluster(2)
    before = client.run(os.getpid)
    marker = tmp_path / "killed"
    client.register_plugin(ExitDuringBatch(marker, nth=2))
    address = cluster.scheduler_address
    run_optimization(profile, plant_fmu, tmp_path / "dask", stages=("tonic",), progress=None, cluster=address)
    killed, key = marker.read_text().split()
    assert killed in before and "run_on_worker" in key
    assert not psutil.pid_exists(before[killed])  # that worker process really died mid-batch
    client.wait_for_workers(2, timeout=60)  # and its nanny started a new one
    assert killed not in client.run(os.getpid)
    assert_same_results(tmp_path / "ref", tmp_path / "dask")


@pytest.mark.slow
def test_an_optimization_over_tls_with_the_credentials_in_the_environment(
    plant_fmu, tiny_profile, tmp_path, local_cluster, tls_certificate
):
    cert, key = tls_certificate
    endpoints = {
        f"tls_{who}_{part}": path
        for who in ("scheduler", "worker", "client")
        for part, path in (("cert", cert), ("key", key))
    }
    security = Security(tls_ca_file=cert, require_encryption=True, **endpoints)
    cluster, _ = local_cluster(1, security=security, protocol="tls://")
    address = cluster.scheduler_address
    assert address.startswith("tls://127.0.0.1:")
    with pytest.raises(ClusterError, match=f"{re.escape(address)} needs TLS credentials"):
        DaskCluster(address, plant_fmu)
    run_optimization(
        load_profile(tiny_profile), plant_fmu, tmp_path / "ref", stages=("tonic",), workers=1, progress=None
    )
    # the recipe of docs/cluster.md: the client's certificate through Dask's environment variables
    env = os.environ | {
        "DASK_DISTRIBUTED__COMM__TLS__CA_FILE": cert,
        "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": cert,
        "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": key,
    }
    out = tmp_path / "tls"
    _optimize(
        plant_fmu, out, "--profile", str(tiny_profile), "--stage", "tonic", "--cluster", address, env=env
    )
    assert_same_results(tmp_path / "ref", out)


def test_a_local_cluster_listens_on_the_loopback_interface_only_and_gives_the_in_process_costs(plant_fmu):
    experiment = load_profile("quick").experiment
    X = _swarm(plant_fmu, 3)
    expected_costs, expected_scores = evaluate_chunk(str(plant_fmu), experiment, X, "compiled")
    with SwarmEvaluator(plant_fmu, experiment, workers=1, backend="compiled", cluster="local") as evaluator:
        processes = [psutil.Process(), *psutil.Process().children(recursive=True)]
        listening = {
            (c.laddr.ip, c.laddr.port)
            for p in processes
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        }
        assert len(listening) >= 3  # scheduler, worker, nanny
        assert {ip for ip, _ in listening} == {"127.0.0.1"}, listening
        costs = evaluator(X)
        assert evaluator.describe()["workers"] == 1
    assert costs.tobytes() == expected_costs.tobytes()
    assert evaluator.last_scores == expected_scores


def test_the_fmu_is_written_to_each_worker_and_checked_there(plant_fmu, local_cluster):
    _, client = local_cluster(2)
    shipped = ShippedFmu(plant_fmu)
    client.register_plugin(shipped)

    def copy(dask_worker, name=shipped.name):
        plugin = dask_worker.plugins[name]
        path = Path(plugin.local_path)
        return id(plugin), str(path.parent) == dask_worker.local_directory, file_sha256(path)

    first = client.run(copy)
    assert {c[1:] for c in first.values()} == {(True, file_sha256(plant_fmu))}
    # another run registering the same FMU leaves the verified copies (and the batches using them) alone
    client.register_plugin(ShippedFmu(plant_fmu))
    assert client.run(copy) == first


def test_an_fmu_whose_hash_differs_on_the_worker_is_refused(plant_fmu, local_cluster):
    _, client = local_cluster(1)
    (worker,) = client.nthreads()
    shipped = ShippedFmu(plant_fmu)
    shipped.data = shipped.data[:-1] + bytes([shipped.data[-1] ^ 0xFF])  # one byte altered on the way
    message = f"arrived on worker {worker} with SHA-256 [0-9a-f]{{64}}, expected {shipped.sha256}"
    with pytest.raises(ClusterError, match=message):
        client.register_plugin(shipped)
    # a batch sent to that worker anyway is refused instead of run on an unverified file
    experiment, X = load_experiment("fsa_quick"), _swarm(plant_fmu, 1)
    job = (experiment, X, "compiled")
    future = client.submit(run_on_worker, shipped.name, evaluate_chunk, job, pure=False)
    with pytest.raises(ClusterError, match=f"worker {re.escape(worker)} has no verified copy of the FMU"):
        future.result()


def test_a_worker_with_another_environment_is_refused(plant_fmu, local_cluster):
    _, client = local_cluster(1)
    shipped = ShippedFmu(plant_fmu)
    shipped.environment = shipped.environment | {"numpy": "1.0.0"}
    with pytest.raises(ClusterError, match=rf"numpy 1\.0\.0 \(client\) vs {re.escape(np.__version__)}"):
        client.register_plugin(shipped)


def test_an_unreachable_scheduler_is_named(plant_fmu, tiny_profile, tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    # Dask's own connect timeout (30 s) is not waited for: the command states its own
    status = main(
        ["optimize", "--profile", str(tiny_profile), "--fmu", str(plant_fmu), "--out", str(tmp_path / "out")]
        + ["--cluster", address]
    )
    assert status == 2
    err = capsys.readouterr().err
    assert f"error: cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S:g} s" in err


@pytest.mark.parametrize(
    ("value", "workers", "message"),
    [
        ("localhost:8786", None, "--cluster 'localhost:8786': expected 'local' or a scheduler address"),
        ("http://host:8786", None, "--cluster 'http://host:8786'"),
        ("tcp://host", None, "--cluster 'tcp://host'"),
        ("tcp://host:70000", None, "--cluster 'tcp://host:70000'"),
        ("tcp://host:8786", 4, "--workers 4: the cluster at tcp://host:8786 has its own workers"),
        ("local", 0, "--workers must be >= 1, got 0"),
    ],
)
def test_bad_cluster_values_are_refused(value, workers, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        check_cluster(value, workers)


@pytest.mark.parametrize(
    "value", ["local", "tcp://10.0.0.5:8786", "tls://node-1.example.org:8786", "tcp://[::1]:1"]
)
def test_cluster_values_that_are_accepted(value):
    check_cluster(value)


def test_a_scheduler_without_this_project_is_named(plant_fmu, tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    blocked = (
        "import sys; sys.modules['pipeline'] = None; from distributed.cli.dask_scheduler import main; main()"
    )
    command = [sys.executable, "-c", blocked, "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
    scheduler = subprocess.Popen(
        command + ["--scheduler-file", str(scheduler_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        address = scheduler_address(scheduler_file)
        with pytest.raises(ClusterError, match=f"the Dask scheduler at {re.escape(address)} cannot import"):
            DaskCluster(address, plant_fmu)
    finally:
        scheduler.terminate()
        scheduler.wait(30)
