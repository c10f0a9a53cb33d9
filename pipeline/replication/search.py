"""Search the declared space of readings for those under which the study's own values reproduce its findings.

Two steps (docs/replication.md):

1. a space-filling sample (Latin hypercube over every unknown, the named alternatives as equal shares of
   [0, 1]) finds the regions where each combination of alternatives comes closest;
2. for the most promising combinations, a particle swarm (the textbook variant) over the continuous unknowns,
   started from the best sampled point, maximizes the scorecard margin: the smallest slack of the thresholds
   of rows 2-4 and of the cost precondition of row 5 (pipeline.replication.evaluate.margin), and of the
   tonic-landscape prediction of row 5 when asked, so that the reading it returns passes with the most
   room, not on a knife's edge. Row 5 itself is then judged by running the PSO.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from pipeline.optim.problem import Problem
from pipeline.optim.pso import PSOConfig, minimize
from pipeline.replication.evaluate import PointEvaluator
from pipeline.study.readings import UNKNOWNS, Unknown

CHOICE_UNKNOWNS = tuple(u for u in UNKNOWNS if u.is_choice)
CONTINUOUS_UNKNOWNS = tuple(u for u in UNKNOWNS if not u.is_choice)


def point_from_unit(u: Sequence[float], unknowns: Sequence[Unknown] = UNKNOWNS) -> dict[str, object]:
    """The reading point at unit-cube position u (one coordinate per unknown)."""
    return {k.name: k.from_unit(float(v)) for k, v in zip(unknowns, u, strict=True)}


def unit_from_value(unknown: Unknown, value) -> float:
    """The unit-cube coordinate of a continuous unknown's value (inverse of Unknown.from_unit)."""
    if unknown.scale == "log":
        return float(np.log(value / unknown.low) / np.log(unknown.high / unknown.low))
    return float((value - unknown.low) / (unknown.high - unknown.low))


def combination(point: Mapping[str, object]) -> tuple:
    """The named alternatives of a point, in CHOICE_UNKNOWNS order."""
    return tuple(point[u.name] for u in CHOICE_UNKNOWNS)


def all_combinations() -> list[tuple]:
    return list(itertools.product(*(u.choices for u in CHOICE_UNKNOWNS)))


def space_filling(evaluate: PointEvaluator, n: int, seed: int) -> list[dict]:
    """n Latin-hypercube points over every unknown, each with its measures: [{"point", "measures"}]."""
    units = qmc.LatinHypercube(d=len(UNKNOWNS), seed=seed).random(n)
    points = [point_from_unit(u) for u in units]
    return [{"point": p, "measures": m} for p, m in zip(points, evaluate(points), strict=True)]


def objective(m: Mapping[str, float]) -> float:
    """What the refinement maximizes: the margin of rows 2-4; with the landscape measures (an evaluator
    with landscape=True), the smaller of that and the landscape margin of row 5."""
    return min(m["margin"], m.get("landscape_margin", np.inf))


@dataclass
class _ObjectiveCost:
    evaluate: PointEvaluator
    choices: dict

    def __call__(self, X: np.ndarray) -> np.ndarray:
        points = [self.choices | point_from_unit(x, CONTINUOUS_UNKNOWNS) for x in X]
        return -np.array([objective(m) for m in self.evaluate(points)])


def refine(evaluate: PointEvaluator, start: Mapping[str, object], config: PSOConfig) -> dict:
    """Maximize the objective over the continuous unknowns with the alternatives of `start` held.

    Returns {"point", "measures", "history"} of the best point found (the start itself if nothing beats it).
    """
    choices = {u.name: start[u.name] for u in CHOICE_UNKNOWNS}
    seed = np.clip([unit_from_value(u, start[u.name]) for u in CONTINUOUS_UNKNOWNS], 0.0, 1.0)
    problem = Problem(seed, np.zeros(seed.size), np.ones(seed.size), [u.name for u in CONTINUOUS_UNKNOWNS])
    result = minimize(_ObjectiveCost(evaluate, choices), problem, config, progress=None)
    best = choices | point_from_unit(result.best_position, CONTINUOUS_UNKNOWNS)
    return {
        "point": best,
        "measures": evaluate([best])[0],
        "history": [float(-c) for c in result.history_array("best_cost")],
    }


def run_search(evaluate: PointEvaluator, profile, seed: int, out=None) -> dict:
    """The search on the profile's experiment (its search steps), with its [replication] sizes, its points
    evaluated by `evaluate` (a PointEvaluator of that experiment).

    1. `search_samples` Latin-hypercube points; the best point of each combination of alternatives;
    2. for the `search_combinations` best combinations, a swarm on the margin of rows 2-4;
    3. for the `landscape_combinations` best of those, a second swarm from there on the objective with the
       tonic landscape (row 5's prediction), which costs a grid of 64 trials per passing point.
    With `out`, the sample and each refinement are kept (out/samples.json, out/refined.json) and reused by a
    rerun with the same sizes and seed, so an interrupted search continues where it stopped.
    """
    import json
    from pathlib import Path

    sizes = profile.replication
    config = PSOConfig(
        variant="standard",
        n_particles=sizes["search_particles"],
        n_epochs=sizes["search_epochs"],
        w=0.7,
        c1=1.5,
        c2=1.5,
        rng_seed=seed,
    )
    kept = Path(out) / "samples.json" if out is not None else None
    progress = Path(out) / "refined.json" if out is not None else None
    identity = {"n": sizes["search_samples"], "seed": seed, "experiment": repr(profile.experiment)}
    samples, done = None, []
    if kept is not None and kept.is_file():
        saved = json.loads(kept.read_text())
        samples = saved["samples"] if saved.get("identity") == identity else None
    if samples is not None and progress.is_file():
        saved = json.loads(progress.read_text())
        done = saved["refined"] if saved.get("identity") == identity | {"sizes": dict(sizes)} else []

    def keep(path, data):
        if path is not None:
            from pipeline.cosim.runfiles import write_json

            path.parent.mkdir(parents=True, exist_ok=True)
            write_json(path, data)

    def step(evaluate, kind, start):
        """One refinement, or its kept result from an interrupted run."""
        for r in done:
            if r["step"] == kind and r["start"]["point"] == start["point"]:
                return r
        r = refine(evaluate, start["point"], config)
        r |= {"objective": objective(r["measures"]), "start": start, "step": kind}
        done.append(r)
        keep(progress, {"identity": identity | {"sizes": dict(sizes)}, "refined": done})
        return r

    before = evaluate.evaluations
    evaluate.landscape = False  # the sample and the margin step: rows 2-4 only
    if samples is None:
        samples = space_filling(evaluate, sizes["search_samples"], seed)
        keep(kept, {"identity": identity, "samples": samples})
    best: dict[tuple, dict] = {}
    for sample in samples:
        key = combination(sample["point"])
        if key not in best or sample["measures"]["margin"] > best[key]["measures"]["margin"]:
            best[key] = sample
    order = sorted(best, key=lambda k: -best[k]["measures"]["margin"])
    refined = [step(evaluate, "margin", best[key]) for key in order[: sizes["search_combinations"]]]
    refined.sort(key=lambda r: -r["objective"])
    evaluate.landscape = True  # the same workers, now also scanning the tonic landscape
    for r in list(refined[: sizes["landscape_combinations"]]):
        refined.append(step(evaluate, "landscape", {"point": r["point"], "measures": r["measures"]}))
    refined.sort(key=lambda r: (r["step"] != "landscape", -r["objective"]))
    return {
        "profile": profile.name,
        "sizes": dict(sizes),
        "samples": samples,
        "combinations": [
            {"combination": dict(zip([u.name for u in CHOICE_UNKNOWNS], k, strict=True)), **best[k]}
            for k in order
        ],
        "refined": refined,
        "evaluations": evaluate.evaluations - before,
    }


def markdown(result: dict) -> str:
    """The search's evidence: each combination's best sampled margin, and the refined points."""
    names = [u.name for u in CHOICE_UNKNOWNS]
    lines = ["| " + " | ".join(names) + " | best sampled margin |", "|---" * (len(names) + 1) + "|"]
    for row in result["combinations"]:
        values = [str(row["combination"][n]) for n in names]
        lines.append("| " + " | ".join(values) + f" | {row['measures']['margin']:.3f} |")
    lines += ["", "| step | refined point | margin | landscape margin | objective |", "|---|---|---|---|---|"]
    for r in result["refined"]:
        point = ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r["point"].items()
        )
        m = r["measures"]
        lines.append(
            f"| {r['step']} | {point} | {m['margin']:.3f} | "
            f"{m.get('landscape_margin', float('nan')):.3f} | "
            f"{r['objective']:.3f} |"
        )
    return "\n".join(lines) + "\n"
