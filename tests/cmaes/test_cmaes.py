"""CMA-ES (pipeline.optim.cmaes): it finds known minima within bounds, starts from the seed, penalizes
failures, and a killed run resumes bit for bit; foreign, damaged or unreproducible checkpoints are refused."""

import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cmaes_cases import SHIFT, kill_test_run, rosenbrock_problem, shifted_rosenbrock, wavy

from pipeline.optim.checkpoint import CheckpointError, CheckpointMismatchError, encode_envelope
from pipeline.optim.cmaes import CMAESConfig, budget_epochs, default_population, load_checkpoint, minimize
from pipeline.optim.problem import Problem

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_finds_the_minimum_of_a_shifted_bounded_rosenbrock(seed):
    problem = rosenbrock_problem()
    result = minimize(shifted_rosenbrock, problem, CMAESConfig(n_epochs=2000, rng_seed=seed), progress=None)
    # the minimum 0 at SHIFT: Rosenbrock's curved valley is what a search along the axes fails on
    assert result.best_cost < 1e-8
    np.testing.assert_allclose(result.best_position, SHIFT, atol=1e-3)
    assert result.n_evaluations == default_population(4) * (result.epochs_completed + 1)


def test_a_minimum_outside_the_box_is_found_on_its_bound():
    # the sphere's minimum at (5, -5, 0) lies outside [-1, 1]^3: the bounded minimum is (1, -1, 0)
    problem = Problem(np.full(3, 0.5), -np.ones(3), np.ones(3))
    target = np.array([5.0, -5.0, 0.0])
    result = minimize(lambda X: np.sum((X - target) ** 2, axis=1), problem, CMAESConfig(n_epochs=300))
    np.testing.assert_allclose(result.best_position, [1.0, -1.0, 0.0], atol=1e-4)
    assert result.best_cost == pytest.approx(32.0, abs=1e-3)


def test_every_candidate_stays_in_the_box_and_the_seed_comes_first():
    problem = Problem([0.2, 5.0], [0.1, -10.0], [0.3, 10.0])
    seen = []

    def cost(X):
        seen.append(np.array(X))
        return wavy(X)

    result = minimize(cost, problem, CMAESConfig(n_epochs=30, sigma=1.0, rng_seed=4), progress=None)
    assert np.array_equal(seen[0][0], problem.seed)  # the seed is evaluated first, as PSO's particle 0
    everything = np.concatenate(seen)
    assert np.all(everything >= problem.lower) and np.all(everything <= problem.upper)
    assert result.best_cost <= wavy(problem.seed[None])[0]
    assert result.best_cost == min(float(wavy(x[None])[0]) for x in everything)
    costs = result.history_array("best_cost")
    assert np.all(np.diff(costs) <= 0)


def test_non_finite_costs_get_the_penalty_and_are_logged(caplog):
    problem = Problem(np.zeros(3), -np.ones(3), np.ones(3))

    def cost(X):
        values = np.sum(X**2, axis=1)
        values[X[:, 0] > 0.3] = math.nan
        return values

    with caplog.at_level(logging.WARNING, logger="pipeline.optim.pso"):
        result = minimize(cost, problem, CMAESConfig(n_epochs=15, rng_seed=2, penalty=50.0), progress=None)
    assert result.n_penalized > 0
    penalized = np.concatenate([g.penalized for g in result.generations])
    costs = np.concatenate([g.costs for g in result.generations])
    assert np.all(costs[penalized] == 50.0)
    assert "candidate" in caplog.text and "penalized with 50.0" in caplog.text
    assert result.best_cost < 1e-2


def test_the_budget_matches_the_swarm():
    # the study's 20 x (200 + 1) evaluations: 7 x 574 = 4018 <= 4020 < 7 x 575
    assert budget_epochs(20 * 201, 7) == 573
    assert default_population(3) == 7 and default_population(14) == 11
    with pytest.raises(ValueError, match="less than one generation of 7"):
        budget_epochs(6, 7)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"population": 1}, "population must be an integer >= 2"),
        ({"sigma": 0.0}, "sigma must be > 0"),
        ({"sigma": 1.5}, r"sigma must be a fraction of the bound width in \(0, 1\]"),
        ({"n_epochs": -1}, "n_epochs must be an integer >= 0"),
        ({"rng_seed": True}, "rng_seed must be an integer"),
    ],
)
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CMAESConfig(**kwargs)


CONFIG = CMAESConfig(n_epochs=12, rng_seed=5)


def _problem():
    return kill_test_run(0)[0]


def test_an_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path):
    reference = minimize(wavy, _problem(), CONFIG, progress=None)
    calls = []

    def failing(X):
        calls.append(1)
        if len(calls) == 6:
            raise RuntimeError("the cluster went away")
        return wavy(X)

    checkpoint = tmp_path / "run.ckpt"
    with pytest.raises(RuntimeError, match="went away"):
        minimize(failing, _problem(), CONFIG, checkpoint=checkpoint, progress=None)
    assert load_checkpoint(checkpoint)[0].epochs_completed == 4
    evaluated = []

    def counting(X):
        evaluated.append(len(X))
        return wavy(X)

    resumed = minimize(counting, _problem(), CONFIG, checkpoint=checkpoint, resume=True, progress=None)
    assert resumed.to_dict() == reference.to_dict()
    assert len(evaluated) == CONFIG.n_epochs - 4  # the replay evaluates nothing
    # extending a finished run equals the longer run
    longer = replace(CONFIG, n_epochs=20)
    extended = minimize(wavy, _problem(), longer, checkpoint=checkpoint, resume=True, progress=None)
    assert extended.to_dict() == minimize(wavy, _problem(), longer, progress=None).to_dict()


def test_a_killed_process_resumes_bit_for_bit(tmp_path):
    n_epochs = 80  # far more than the 8 awaited, so that a slow machine still kills it mid-run
    problem, config = kill_test_run(n_epochs)
    reference = minimize(wavy, problem, config, progress=None)
    assert not reference.stop, "the reference must run all its epochs for the count below"
    checkpoint, out, calls = tmp_path / "run.ckpt", tmp_path / "out.json", tmp_path / "calls.txt"
    env = dict(os.environ, PYTHONPATH=f"{REPO}{os.pathsep}{HERE}")
    command = [
        sys.executable,
        str(HERE / "run_cmaes.py"),
        str(checkpoint),
        str(out),
        str(calls),
        str(n_epochs),
    ]
    log = open(tmp_path / "child.log", "wb")  # noqa: SIM115 - closed in the finally below
    child = subprocess.Popen(command + ["0.03"], env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        completed = -1
        while completed < 8:
            assert child.poll() is None, (
                f"the run ended before it was killed: {(tmp_path / 'child.log').read_text()}"
            )
            assert time.monotonic() < deadline, "no checkpoint progress within 60 s"
            time.sleep(0.01)
            if checkpoint.exists():
                completed = load_checkpoint(checkpoint)[0].epochs_completed
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        log.close()
    assert child.returncode == -signal.SIGKILL and not out.exists()
    saved = load_checkpoint(checkpoint)[0].epochs_completed
    started = len(calls.read_text().splitlines())
    assert saved >= started - 2  # at most the generation in progress is lost
    subprocess.run(command + ["0", "--resume"], env=env, check=True, timeout=120)
    assert json.loads(out.read_text()) == reference.to_dict()
    assert len(calls.read_text().splitlines()) == started + (n_epochs - saved)


@pytest.fixture()
def checkpoint(tmp_path):
    path = tmp_path / "run.ckpt"
    minimize(wavy, _problem(), replace(CONFIG, n_epochs=3), checkpoint=path, progress=None)
    return path


def test_an_existing_checkpoint_is_never_overwritten(checkpoint):
    with pytest.raises(FileExistsError, match="already exists"):
        minimize(wavy, _problem(), CONFIG, checkpoint=checkpoint, progress=None)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        minimize(wavy, _problem(), CONFIG, checkpoint=checkpoint.with_name("none"), resume=True)


@pytest.mark.parametrize(
    "config, expected",
    [(replace(CONFIG, rng_seed=6), "rng_seed: checkpoint 5, now 6"), (replace(CONFIG, sigma=0.3), "sigma")],
)
def test_a_checkpoint_of_another_run_is_refused(checkpoint, config, expected):
    with pytest.raises(CheckpointMismatchError, match=expected):
        minimize(wavy, _problem(), config, checkpoint=checkpoint, resume=True, progress=None)


def test_a_damaged_checkpoint_is_refused(checkpoint):
    data = bytearray(checkpoint.read_bytes())
    data[-20] ^= 0x01
    checkpoint.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum"):
        minimize(wavy, _problem(), CONFIG, checkpoint=checkpoint, resume=True, progress=None)
    checkpoint.write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(CheckpointError, match="truncated"):
        load_checkpoint(checkpoint)


def test_a_checkpoint_whose_replay_differs_is_refused(checkpoint):
    # a well-formed checkpoint with one recorded candidate moved: what another pycma would have asked
    result, rng_state = load_checkpoint(checkpoint)
    body = result.to_dict()
    body["generations"][1]["unit"][2][0] += 1e-9
    payload = {"result": body, "rng_state": rng_state}
    checkpoint.write_bytes(encode_envelope("pipeline.optim.cmaes checkpoint", 1, payload))
    with pytest.raises(CheckpointError, match="replaying generation 1 gives other candidates"):
        minimize(wavy, _problem(), CONFIG, checkpoint=checkpoint, resume=True, progress=None)
