"""Fixtures of the cluster tests: small LocalClusters that are always closed, and a check that no
process a test started outlives it."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from distributed import Client, LocalCluster


def _children() -> dict[int, str]:
    found = {}
    for p in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            found[p.pid] = " ".join(p.cmdline())
    return found


@pytest.fixture(autouse=True)
def no_leaked_processes():
    """Fail a test that leaves worker, nanny or scheduler processes behind (and end them)."""
    before = set(_children())
    yield
    deadline = time.monotonic() + 15
    while True:
        # the spawn pool's resource tracker lives as long as this process, by design
        left = {
            pid: cmd
            for pid, cmd in _children().items()
            if pid not in before and "resource_tracker" not in cmd
        }
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    for pid in left:
        with contextlib.suppress(psutil.Error):
            psutil.Process(pid).kill()
    assert not left, f"processes left running after the test: {left}"


@pytest.fixture()
def local_cluster():
    """`start(n_workers, **options)` -> (LocalCluster, Client) of single-threaded worker processes on the
    loopback interface; everything started is closed when the test ends, passed or failed."""
    with contextlib.ExitStack() as stack:

        def start(n_workers: int, **options):
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=n_workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    **options,
                )
            )
            return cluster, stack.enter_context(Client(cluster))

        yield start


@pytest.fixture()
def tls_certificate(tmp_path) -> tuple[str, str]:
    """(certificate, key) of a self-signed certificate, made with openssl for this test."""
    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("openssl is not installed: no test certificate for the TLS test")
    cert, key = str(tmp_path / "cert.pem"), str(tmp_path / "key.pem")
    command = [openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1"]
    command += ["-subj", "/CN=balance-fmu test", "-keyout", key, "-out", cert]
    subprocess.run(command, check=True, capture_output=True)
    return cert, key


REPO = Path(__file__).resolve().parents[2]


def scheduler_address(scheduler_file: Path, timeout_s: float = 60.0) -> str:
    """The address a scheduler started with --scheduler-file writes there, once it has."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return json.loads(scheduler_file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            assert time.monotonic() < deadline, f"the scheduler did not write {scheduler_file}"
            time.sleep(0.1)


@pytest.fixture()
def dask_processes(tmp_path):
    """`start(n_workers)` -> the address of a cluster started as docs/cluster.md starts one by hand: a
    `dask scheduler` process and a `dask worker` process of `n_workers` single-threaded workers, on the
    loopback interface, running this checkout; both are stopped when the test ends, passed or failed."""
    started: list[subprocess.Popen] = []
    env = os.environ | {"PYTHONPATH": str(REPO)}
    dask = [sys.executable, "-m", "dask"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env, "cwd": tmp_path}

    def start(n_workers: int) -> str:
        scheduler_file = tmp_path / "scheduler.json"
        command = [*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
        started.append(subprocess.Popen([*command, "--scheduler-file", str(scheduler_file)], **quiet))
        address = scheduler_address(scheduler_file)
        command = [*dask, "worker", address, "--nworkers", str(n_workers), "--nthreads", "1"]
        command += ["--host", "127.0.0.1", "--no-dashboard", "--local-directory", str(tmp_path / "workers")]
        started.append(subprocess.Popen(command, **quiet))
        with Client(address, timeout=30) as client:
            client.wait_for_workers(n_workers, timeout=120)
        return address

    try:
        yield start
    finally:
        for process in reversed(started):  # the workers first, then the scheduler
            process.terminate()
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
