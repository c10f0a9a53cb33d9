"""Result object, history CSV/JSON, progress reporting, and the two-stage sub-problem helper."""

import csv
import io
import json
import re
import sys

import numpy as np
import pytest
from pso_cases import BALANCE_NAMES, NormalizedDistance, balance_like_problem, wavy_batch

from pipeline.optim.progress import EpochProgress, resolve_progress
from pipeline.optim.pso import (
    HISTORY_COLUMNS,
    Problem,
    ProgressUpdate,
    PSOConfig,
    PSOResult,
    minimize,
    subproblem,
)
from pipeline.run.progress import format_duration


@pytest.fixture(scope="module")
def result():
    return minimize(wavy_batch, balance_like_problem(), PSOConfig(n_particles=8, n_epochs=15), progress=False)


def test_result_contents(result):
    assert result.epochs_completed == 15 and len(result.history) == 16
    assert [r.epoch for r in result.history] == list(range(16))
    assert result.n_evaluations == 8 * 16 and result.n_penalized == 0
    assert result.best_cost == result.pbest_costs.min() == result.history[-1].best_cost
    np.testing.assert_array_equal(result.best_position, result.history[-1].best_position)
    assert list(result.best_params) == list(BALANCE_NAMES)
    np.testing.assert_array_equal(result.costs, wavy_batch(result.positions))
    width = result.problem.upper - result.problem.lower
    assert result.history[-1].spread == np.mean(result.positions.std(axis=0) / width)
    assert result.history[-1].mean_cost == np.mean(result.costs)
    assert 0.0 <= min(result.history_array("spread")) and max(result.history_array("spread")) <= 0.5
    with pytest.raises(ValueError, match="unknown history column 'cost'"):
        result.history_array("cost")
    with pytest.raises(ValueError, match="read-only"):
        result.positions[0, 0] = 1.0


def test_result_json_round_trip(result, tmp_path):
    text = json.dumps(result.to_dict(), allow_nan=False)
    again = PSOResult.from_dict(json.loads(text))
    assert again.to_dict() == result.to_dict()
    result.write_json(tmp_path / "r.json")
    assert PSOResult.read_json(tmp_path / "r.json").to_dict() == result.to_dict()
    with pytest.raises(ValueError, match=r"expects exactly the keys .*got \['best'"):
        PSOResult.from_dict({"best": 1})
    tampered = json.loads(text)
    tampered["best"]["cost"] = -1.0
    with pytest.raises(ValueError, match="stored best entry"):
        PSOResult.from_dict(tampered)
    tampered = json.loads(text)
    tampered["config"]["c1"] = 0.3
    with pytest.raises(ValueError, match="stored fingerprint does not match"):
        PSOResult.from_dict(tampered)


def test_history_csv(result, tmp_path):
    path = tmp_path / "history.csv"
    result.write_history_csv(path)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(HISTORY_COLUMNS) + [f"best:{name}" for name in BALANCE_NAMES]
    assert len(rows) == 17
    for row, record in zip(rows[1:], result.history, strict=True):
        assert int(row[0]) == record.epoch
        assert float(row[1]) == record.best_cost and float(row[2]) == record.mean_cost
        assert float(row[3]) == record.spread and int(row[4]) == record.n_penalized
        assert tuple(float(v) for v in row[5:]) == record.best_position


def test_progress_callback_sees_every_epoch_in_order():
    updates = []
    minimize(
        wavy_batch, balance_like_problem(), PSOConfig(n_particles=4, n_epochs=6), progress=updates.append
    )
    assert [u.epoch for u in updates] == list(range(7))
    assert all(u.n_epochs == 6 and u.eta_s is not None and u.eta_s >= 0 for u in updates)
    assert updates[-1].eta_s == 0.0
    assert [u.best_cost for u in updates] == sorted((u.best_cost for u in updates), reverse=True)


def test_progress_after_resume_counts_only_new_epochs(tmp_path):
    path, updates = tmp_path / "c.ckpt", []
    minimize(wavy_batch, balance_like_problem(), PSOConfig(n_particles=4, n_epochs=3), checkpoint=path)
    minimize(
        wavy_batch,
        balance_like_problem(),
        PSOConfig(n_particles=4, n_epochs=5),
        checkpoint=path,
        resume=True,
        progress=updates.append,
    )
    assert [u.epoch for u in updates] == [4, 5]


def test_epoch_progress_writes_lines_when_not_on_a_terminal():
    stream = io.StringIO()
    report = EpochProgress("optimize tonic", stream=stream, interval_s=0.0)
    report(ProgressUpdate(0, 20, 0.0123, 0.5, 0.1, 0, 3.0, None))
    report(ProgressUpdate(20, 20, 0.001, 0.5, 0.1, 2, 12.0, 0.0))
    first, last = stream.getvalue().splitlines()
    assert re.fullmatch(r"optimize tonic: 0/20 epochs \(0%\), \d+s elapsed, ETA \?, best=1\.2300e-02", first)
    assert re.fullmatch(
        r"optimize tonic: 20/20 epochs \(100%\), \d+s elapsed, best=1\.0000e-03, penalized=2", last
    )


def test_auto_progress_is_a_bar_on_a_terminal_and_lines_otherwise(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert isinstance(resolve_progress("auto"), EpochProgress)
    minimize(wavy_batch, balance_like_problem(), PSOConfig(n_particles=3, n_epochs=2))
    assert re.fullmatch(
        r"PSO: 2/2 epochs \(100%\), \d+s elapsed, best=-?\d\.\d{4}e[+-]\d\d\n", sys.stderr.getvalue()
    )
    monkeypatch.setattr(sys, "stderr", Tty())
    assert resolve_progress(False) is None and resolve_progress(None) is None
    minimize(wavy_batch, balance_like_problem(), PSOConfig(n_particles=3, n_epochs=2))
    written = sys.stderr.getvalue()
    assert "\r" in written and "PSO: 100%" in written and "2/2 [" in written  # tqdm's bar, redrawn in place


def test_format_duration():
    assert [format_duration(s) for s in (None, 0.4, 59.6, 65, 3725.2)] == [
        "?",
        "0s",
        "1m00s",
        "1m05s",
        "1h02m05s",
    ]


FULL_NAMES = (
    "Kd.I_tonic",
    "Kp.I_tonic",
    "Kt.I_tonic",
    "Kp_exc.E_s",
    "Kp_exc.g_s",
    "Kp_inh.E_s",
    "Kp_inh.g_s",
)
FULL_VALUES = np.array([12.5, 13.5, 0.8, 134.0, 2.2, -60.0, 20.0])


def test_subproblem_maps_between_sub_and_full_vectors():
    sub = subproblem(FULL_NAMES, FULL_VALUES, ["Kp_inh.E_s", "Kd.I_tonic"])
    assert sub.problem.names == ("Kp_inh.E_s", "Kd.I_tonic")
    np.testing.assert_array_equal(sub.problem.seed, [-60.0, 12.5])
    np.testing.assert_allclose(sub.problem.lower, [-72.0, 10.0])
    assert sub.problem.fixed == {
        n: v for n, v in zip(FULL_NAMES, FULL_VALUES, strict=True) if n not in sub.problem.names
    }
    full = sub.expand([-55.0, 11.0])
    np.testing.assert_array_equal(full, [11.0, 13.5, 0.8, 134.0, 2.2, -55.0, 20.0])
    np.testing.assert_array_equal(sub.restrict(full), [-55.0, 11.0])
    batch = sub.expand(np.array([[-55.0, 11.0], [-50.0, 14.0]]))
    assert batch.shape == (2, 7) and batch[1, 0] == 14.0 and batch[1, 5] == -50.0
    seen = []
    wrapped = sub.wrap(lambda X: seen.append(X) or X[:, 0])
    np.testing.assert_array_equal(wrapped(np.array([[-55.0, 11.0]])), [11.0])
    assert seen[0].shape == (1, 7)
    with pytest.raises(ValueError, match=r"expected \(2,\) or \(m, 2\)"):
        sub.expand([1.0, 2.0, 3.0])
    # Bounds for parameters that are not free in this stage are ignored; zero seeds need explicit ones.
    zero = subproblem(("a", "b"), [0.0, 5.0], ["a"], bounds={"a": (-1, 1), "b": (0, 9)})
    np.testing.assert_array_equal([zero.problem.lower[0], zero.problem.upper[0]], [-1.0, 1.0])


def test_two_stage_search(tmp_path):
    # Tonic currents first, then synapses from stage 1's best, as in the study. The cost is a normalized
    # distance to a target inside all bands, so both stages must improve.
    full = Problem.around(FULL_VALUES, FULL_NAMES)
    target = FULL_VALUES * np.array([0.9, 1.1, 0.85, 1.05, 0.95, 1.08, 1.1])
    cost = NormalizedDistance(full, target)
    config = PSOConfig(n_particles=12, n_epochs=60, rng_seed=2)

    stage1 = subproblem(FULL_NAMES, FULL_VALUES, FULL_NAMES[:3])
    result1 = minimize(stage1.wrap(cost), stage1.problem, config, checkpoint=tmp_path / "s1.ckpt")
    after1 = stage1.expand(result1.best_position)
    stage2 = subproblem(FULL_NAMES, after1, FULL_NAMES[3:])
    result2 = minimize(stage2.wrap(cost), stage2.problem, config, checkpoint=tmp_path / "s2.ckpt")
    final = stage2.expand(result2.best_position)

    np.testing.assert_array_equal(final[:3], result1.best_position)
    assert stage2.problem.fixed == dict(zip(FULL_NAMES[:3], result1.best_position.tolist(), strict=True))
    c0, c1, c2 = cost(np.array([FULL_VALUES, after1, final]))
    assert c1 < c0 and c2 < 0.5 * c1
    assert result2.best_cost == c2
    # Stage 2's identity includes stage 1's outcome: resuming it after a different stage 1 is refused.
    other = subproblem(FULL_NAMES, stage1.expand(stage1.problem.seed), FULL_NAMES[3:])
    with pytest.raises(ValueError, match="fixed"):
        minimize(other.wrap(cost), other.problem, config, checkpoint=tmp_path / "s2.ckpt", resume=True)


def test_log_scale_subproblem_searches_orders_of_magnitude():
    # The tonic stage: coordinates are natural logarithms over [0.05x, 2x] of the seeds, named so.
    sub = subproblem(FULL_NAMES, FULL_VALUES, FULL_NAMES[:3], log_range=(0.05, 2.0))
    assert sub.log_scale and sub.problem.names == tuple(f"log({n})" for n in FULL_NAMES[:3])
    np.testing.assert_allclose(np.exp(sub.problem.lower), FULL_VALUES[:3] * 0.05)
    np.testing.assert_allclose(np.exp(sub.problem.upper), FULL_VALUES[:3] * 2.0)
    # the study's PSO tonic currents (Table 1) lie inside: 4.2, 1.42, 0.08 nA for Kd, Kp, Kt
    study = np.log([4.2, 1.42, 0.08])
    assert np.all(sub.problem.lower < study) and np.all(study < sub.problem.upper)
    full = sub.expand(np.log([4.2, 1.42, 0.08]))
    np.testing.assert_allclose(full[:3], [4.2, 1.42, 0.08], rtol=1e-15)
    np.testing.assert_array_equal(full[3:], FULL_VALUES[3:])
    np.testing.assert_allclose(sub.restrict(full), study, rtol=1e-15)
    np.testing.assert_allclose(sub.expand(sub.problem.seed), FULL_VALUES, rtol=1e-15)
    with pytest.raises(ValueError, match="positive seeds"):
        subproblem(FULL_NAMES, FULL_VALUES, ["Kp_inh.E_s"], log_range=(0.05, 2.0))
    with pytest.raises(ValueError, match="0 < lower < 1 < upper"):
        subproblem(FULL_NAMES, FULL_VALUES, FULL_NAMES[:3], log_range=(0.5, 0.9))
