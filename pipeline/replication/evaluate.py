"""Score readings of the open choices on the study's two published controllers, fast.

A reading point (a mapping unknown -> value) becomes an experiment with those [design] and [plant] values;
the study's Hilts and PSO parameter sets run side by side through the FMU on the compiled path, and the
scorecard's measures of rows 2-4 come back, with the study cost of both sets and a single
"margin" that is positive exactly when those rows pass and the PSO values cost less than the Hilts values
(the precondition for a PSO from the Hilts seed to move towards them). The screening (SALib) and the search
call this on many points, on worker processes.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.cosim.compiled import CompiledClosedLoop
from pipeline.replication import scorecard as sc
from pipeline.replication.metrics import periodic_shares, tension_floor
from pipeline.run.executors import open_executor
from pipeline.study.balance import GAIN_NEURONS, STUDY_HILTS, STUDY_PSO, build_balance_network
from pipeline.study.cost import window_mask
from pipeline.study.experiment import Experiment
from pipeline.study.readings import split_values

#: The measures returned for every point (NaN where a run failed).
MEASURES = (
    "hilts_rms_deg",
    "hilts_non_harmonic_share",
    "hilts_cost",
    "pso_rms_deg",
    "pso_lag_deg",
    "pso_floor_min",
    "pso_floor_max",
    "pso_cost",
    "tracking_ratio",
    "margin",
)


#: The margin of a point whose runs failed (below any real margin of a working point)
FAILED_MARGIN = -10.0


def with_values(experiment: Experiment, values: Mapping[str, object]) -> Experiment:
    """The experiment with these unknowns' values on top of its reading and overrides."""
    design, plant = split_values(values)
    return dataclasses.replace(
        experiment, design={**experiment.design, **design}, plant={**experiment.plant, **plant}
    )


def slacks(m: Mapping[str, float]) -> dict[str, float]:
    """Each threshold's slack as a fraction of the threshold: positive where it holds, negative where not.

    The thresholds are the scorecard's rows 2-4, and the precondition of row 5 that the study's PSO values
    cost less than its Hilts values. NaN where a measure is NaN (a failed run).
    """
    return {
        "tracking_ratio": (m["tracking_ratio"] - sc.ERRATIC_TRACKING_RATIO) / sc.ERRATIC_TRACKING_RATIO,
        "erratic_share": (m["hilts_non_harmonic_share"] - sc.ERRATIC_SHARE) / sc.ERRATIC_SHARE,
        "pso_rms": (sc.TRACKING_RMS_MAX_DEG - m["pso_rms_deg"]) / sc.TRACKING_RMS_MAX_DEG,
        "lag_low": (m["pso_lag_deg"] - sc.LAG_RANGE_DEG[0]) / sc.LAG_RANGE_DEG[0],
        "lag_high": (sc.LAG_RANGE_DEG[1] - m["pso_lag_deg"]) / sc.LAG_RANGE_DEG[1],
        "floor_low": (m["pso_floor_min"] - sc.FLOOR_RANGE[0]) / sc.FLOOR_RANGE[0],
        "floor_high": (sc.FLOOR_RANGE[1] - m["pso_floor_max"]) / sc.FLOOR_RANGE[1],
        "cost_order": (m["hilts_cost"] - m["pso_cost"]) / max(m["hilts_cost"], 1e-9),
    }


def margin(m: Mapping[str, float]) -> float:
    """The smallest slack (see slacks): > 0 exactly when every threshold holds; FAILED_MARGIN for a
    failed run."""
    values = list(slacks(m).values())
    return float(min(values)) if all(math.isfinite(v) for v in values) else FAILED_MARGIN


#: The tonic-current grid of the landscape measure, in multiples of the Hilts seeds: every combination of
#: these brackets the study's PSO values (0.105x, 0.336x, 0.1x), and UPWARD moves each current alone.
LANDSCAPE_FACTORS = (0.1, 0.33, 1.0)
UPWARD = 2.0
LANDSCAPE_MEASURES = ("landscape_kp", "landscape_kd", "landscape_kt", "landscape_cost", "landscape_margin")


def _landscape(names: list[str], hilts: np.ndarray) -> np.ndarray:
    """The tonic grid's parameter vectors: the Hilts values with the three tonic currents scaled."""
    columns = [names.index(f"{g}.I_tonic") for g in GAIN_NEURONS]
    grid = list(itertools.product(LANDSCAPE_FACTORS, repeat=len(columns)))
    grid += [tuple(UPWARD if j == i else 1.0 for j in range(len(columns))) for i in range(len(columns))]
    grid = np.array(grid)
    X = np.tile(hilts, (len(grid), 1))
    X[:, columns] *= grid
    return X


def evaluate_point(
    fmu_path: str, experiment: Experiment, values: Mapping[str, object], landscape: bool = False
) -> dict[str, float]:
    """The measures of one reading point (see MEASURES).

    landscape: also scan the study cost over a grid of the three tonic currents (LANDSCAPE_FACTORS of the
    Hilts seeds, synapses at Hilts): where its minimum lies predicts where a PSO of the tonic stage from
    the Hilts seed goes, for row 5 (all three decrease, cost no worse than the study-PSO values'). Adds
    LANDSCAPE_MEASURES: the grid minimum's factors, its cost, and the smaller of the two slacks
    (1 - largest factor; (study-PSO cost - grid minimum) / study-PSO cost). The grid runs only for points
    whose margin is positive (the others fail rows 2-4 whatever the landscape).
    """
    x = with_values(experiment, values)
    window = (x.cost.window_start_s, x.cost.window_end_s)
    omega = x.platform.angular_frequency_rad_s
    try:
        names = build_balance_network(x.balance_design()).free_parameter_names()
        X = np.array([[STUDY_HILTS[n] for n in names], [STUDY_PSO[n] for n in names]])
        loop = CompiledClosedLoop(fmu_path, x, len(X))
    except ValueError as exc:  # a design the network refuses
        return dict.fromkeys(MEASURES, math.nan) | {"margin": FAILED_MARGIN, "error": str(exc)}
    with loop:
        trajectories = loop.run(X)
        scores = loop.score(trajectories)
        hilts, pso = (trajectories.run(i) for i in range(2))
    keep = window_mask(hilts["time_s"], *window)
    floors = [tension_floor(pso[f"tension_{m}_N"][keep]) for m in ("cw", "ccw")]
    m = {
        "hilts_rms_deg": scores[0].rms_tracking_error_deg,
        "hilts_non_harmonic_share": periodic_shares(
            hilts["time_s"][keep], hilts["body_angle_deg"][keep], omega
        )["non_harmonic"],
        "hilts_cost": scores[0].cost,
        "pso_rms_deg": scores[1].rms_tracking_error_deg,
        "pso_lag_deg": scores[1].phase_lag_deg,
        "pso_floor_min": min(floors),
        "pso_floor_max": max(floors),
        "pso_cost": scores[1].cost,
    }
    m["tracking_ratio"] = m["hilts_rms_deg"] / m["pso_rms_deg"]
    m = {k: float(v) for k, v in m.items()}
    m["margin"] = margin(m)
    if landscape and m["margin"] > 0:
        grid = _landscape(names, X[0])
        with CompiledClosedLoop(fmu_path, x, len(grid)) as loop:
            costs = np.array([s.cost for s in loop.score(loop.run(grid))])
        costs = np.where(np.isfinite(costs), costs, np.inf)
        best = int(np.argmin(costs))
        factors = _landscape(names, np.ones(len(names)))[best]
        ratios = [float(factors[names.index(f"{g}.I_tonic")]) for g in GAIN_NEURONS]
        m |= dict(zip(LANDSCAPE_MEASURES[:3], ratios, strict=True))
        m["landscape_cost"] = float(costs[best])
        m["landscape_margin"] = float(
            min(1.0 - max(ratios), (m["pso_cost"] - m["landscape_cost"]) / max(m["pso_cost"], 1e-9))
        )
    return m


class PointEvaluator:
    """evaluate_point for batches of points on `workers` processes (default: all cores; killable at any
    moment, so Ctrl-C stops a screening at once) or on the Dask `cluster` (pipeline.run.executors), kept
    between batches; results in order, whatever runs them (each point is computed alone). `landscape`
    (evaluate_point's) may be changed between calls. progress: an optional pipeline.run.progress.Progress,
    advanced by every point evaluated."""

    def __init__(
        self,
        fmu_path: Path,
        experiment: Experiment,
        workers: int | None = None,
        landscape: bool = False,
        progress=None,
        cluster: str | None = None,
    ):
        self.experiment, self.landscape = experiment, landscape
        self._executor = open_executor(fmu_path, workers, cluster)
        self.progress = progress
        self.evaluations = 0

    def __call__(self, points: Sequence[Mapping[str, object]]) -> list[dict[str, float]]:
        jobs = [(self.experiment, dict(p), self.landscape) for p in points]
        results = []
        batch_size = 4 * self._executor.slots()  # batches, so progress moves during long calls
        for start in range(0, len(jobs), batch_size):
            batch = jobs[start : start + batch_size]
            results += self._executor.map(evaluate_point, batch)
            self.evaluations += len(batch)
            if self.progress is not None:
                self.progress.update(self.progress.position + len(batch))
        return results

    def describe(self) -> dict:
        """Where the points are evaluated, for the provenance record."""
        return self._executor.describe()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.close()
            self._executor = None

    def __enter__(self) -> PointEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
