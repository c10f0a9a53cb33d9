"""Fixtures of the cluster tests: small LocalClusters that are always closed, and a check that no
process a test started outlives it."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import time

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
