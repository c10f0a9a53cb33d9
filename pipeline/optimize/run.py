"""The two-stage optimization of the study and its output files.

Stage 1 ("tonic") frees the three tonic currents of the gain neurons; stage 2 ("synapses") frees the seven
synapse groups' E_s and g_max (14 numbers), starting from stage 1's best. Each stage checkpoints after
every epoch and can be resumed; a stage whose result already exists in the output directory is not run
again when resuming.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path

import numpy as np

from pipeline import cmaes, pso
from pipeline.cosim.master import ClosedLoop
from pipeline.cosim.runfiles import write_json
from pipeline.files import atomic_write_text
from pipeline.provenance import record
from pipeline.pso import subproblem
from pipeline.sns.balance import GAIN_NEURONS, STUDY_HILTS, STUDY_PSO, STUDY_SYNAPSE_NUMBERS, SYNAPSE_GROUPS

from .evaluate import SwarmEvaluator
from .profile import Profile

#: each optimizer's minimize and result class (the same contract: pipeline.pso.minimize)
OPTIMIZERS = {"pso": (pso.minimize, pso.PSOResult), "cmaes": (cmaes.minimize, cmaes.CMAESResult)}

STAGES = {
    "tonic": tuple(f"{n}.I_tonic" for n in GAIN_NEURONS),
    "synapses": tuple(f"{g}.{f}" for g in SYNAPSE_GROUPS for f in ("E_s", "g_max")),
}


def _stage_files(out: Path, stage: str) -> dict[str, Path]:
    return {
        "checkpoint": out / f"checkpoint_{stage}.json",
        "result": out / f"stage_{stage}.json",
        "history": out / f"history_{stage}.csv",
    }


def run_optimization(
    profile: Profile,
    fmu_path: Path,
    out: Path,
    stages=("tonic", "synapses"),
    workers: int | None = None,
    resume: bool = False,
    progress="auto",
    cluster: str | None = None,
) -> dict:
    """Run the requested stages in order; write the result files; return the result record.

    `workers` processes evaluate the swarms (default: all cores); with `cluster` ("local" or a scheduler
    address) Dask workers do (SwarmEvaluator)."""
    with ClosedLoop(fmu_path, profile.experiment, 1) as probe:
        spec = probe.network.spec
        names = spec.free_parameter_names()
        seed = spec.free_parameter_defaults()
        guid = probe.fmu.guid
        design = probe.design.to_dict()
    out.mkdir(parents=True, exist_ok=True)  # only once the FMU and the network load
    context = {
        "fmu_guid": guid,
        "experiment": profile.experiment.to_dict(),
        "cost": profile.cost,
        "design": design,
    }
    current = seed.copy()
    stage_records = {}
    previous = _stage_files(out, "tonic")["result"]
    if "tonic" not in stages and previous.is_file():  # stage 2 alone continues from stage 1's best
        stage_records["tonic"], current = _finished_stage(previous, names)
    with SwarmEvaluator(fmu_path, profile.experiment, workers, profile.backend, cluster) as evaluator:
        evaluation = evaluator.describe()
        seed_score = _score(evaluator, seed)
        for stage in stages:
            files = _stage_files(out, stage)
            if resume and files["result"].is_file():
                stage_records[stage], current = _finished_stage(files["result"], names)
                continue
            stage_started = time.perf_counter()
            # the tonic currents on a log scale over [lo, hi] x their seeds (the study's fell by 3-10x), the
            # synapses in the +/- band around theirs (the study's changed by < 10 %)
            log_range = profile.tonic_range if stage == "tonic" else None
            sub = subproblem(
                names,
                current,
                STAGES[stage],
                band=profile.band,
                log_range=log_range,
                context=context | {"stage": stage, "log_range": list(log_range) if log_range else None},
            )
            minimize, _ = OPTIMIZERS[profile.optimizer]
            result = minimize(
                sub.wrap(evaluator),
                sub.problem,
                profile.stage_config(sub.problem.n_dims),
                checkpoint=files["checkpoint"],
                resume=resume and files["checkpoint"].is_file(),
                progress=progress,
            )
            start_score = _score(evaluator, current)
            current = sub.expand(result.best_position)
            best_score = _score(evaluator, current)
            result.write_history_csv(files["history"])
            stage_records[stage] = {
                "stage": stage,
                "optimizer": profile.optimizer,
                "free": list(STAGES[stage]),
                "coordinates": "log" if sub.log_scale else "linear",
                "start_cost": start_score.get("cost"),
                "start_terms": start_score,
                "best_cost": result.best_cost,
                "best_terms": best_score,
                "best_full": dict(zip(names, map(float, current), strict=True)),
                "epochs": result.epochs_completed,
                "evaluations": result.n_evaluations,
                "penalized": result.n_penalized,
                profile.optimizer: result.to_dict(),
                # this invocation's time; a resumed stage reports only the part run after resuming
                "wall_time_s": time.perf_counter() - stage_started,
            }
            write_json(files["result"], stage_records[stage])
    best = dict(zip(names, map(float, current), strict=True))
    record_ = {
        "wall_time_s": sum(r.get("wall_time_s", 0.0) for r in stage_records.values()),
        "profile": profile.to_dict(),
        "design": design,
        "seed": profile.pso.rng_seed,
        "stages": {s: {k: v for k, v in r.items() if k not in OPTIMIZERS} for s, r in stage_records.items()},
        "seed_parameters": dict(zip(names, map(float, seed), strict=True)),
        "seed_cost": seed_score.get("cost"),
        "seed_terms": seed_score,
        "best_parameters": best,
        "provenance": record({"fmu": Path(fmu_path)}, evaluation=evaluation),
    }
    write_json(out / "result.json", record_)
    write_json(out / "best_params.json", best)
    _write_history(out, tuple(stage_records))
    write_tables(out, record_["seed_parameters"], best)
    return record_


def _finished_stage(path: Path, names) -> tuple[dict, np.ndarray]:
    """A finished stage's record and its best full parameter vector."""
    done = json.loads(path.read_text())
    return done, np.array([done["best_full"][n] for n in names])


def _score(evaluator: SwarmEvaluator, x: np.ndarray) -> dict:
    evaluator(np.atleast_2d(x))
    return evaluator.last_scores[0]


def _write_history(out: Path, stages) -> None:
    """history.csv: every stage's per-epoch best cost, mean cost and spread, one table."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["stage", "epoch", "best_cost", "mean_cost", "spread", "n_penalized"])
    for stage in stages:
        path = _stage_files(out, stage)["history"]
        if not path.is_file():
            continue
        with path.open() as handle:
            for row in csv.DictReader(handle):
                writer.writerow(
                    [
                        stage,
                        row["epoch"],
                        row["best_cost"],
                        row["mean_cost"],
                        row["spread"],
                        row["n_penalized"],
                    ]
                )
    atomic_write_text(out / "history.csv", buffer.getvalue())


def _diff_percent(before: float, after: float) -> float:
    return 100.0 * abs(after - before) / abs(before) if before != 0 else math.nan


def tables(seed: dict[str, float], best: dict[str, float]) -> tuple[list[dict], list[dict]]:
    """The study's Tables 1-2 for our run, with the study's published values side by side."""
    table1 = []
    for neuron in GAIN_NEURONS:
        name = f"{neuron}.I_tonic"
        table1.append(
            {
                "neuron": neuron,
                "parameter": "I_app (nA)",
                "seed": seed[name],
                "pso": best[name],
                "diff_percent": _diff_percent(seed[name], best[name]),
                "study_hilts": STUDY_HILTS[name],
                "study_pso": STUDY_PSO[name],
            }
        )
    table2 = []
    for group in SYNAPSE_GROUPS:
        row = {"group": group, "study_synapses": ", ".join(map(str, STUDY_SYNAPSE_NUMBERS[group]))}
        for field in ("E_s", "g_max"):  # mV and uS
            name = f"{group}.{field}"
            row |= {
                f"{field}_seed": seed[name],
                f"{field}_pso": best[name],
                f"{field}_diff_percent": _diff_percent(seed[name], best[name]),
                f"{field}_study_hilts": STUDY_HILTS[name],
                f"{field}_study_pso": STUDY_PSO[name],
            }
        table2.append(row)
    return table1, table2


def _markdown(rows: list[dict]) -> str:
    header = list(rows[0])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in row.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def write_tables(out: Path, seed: dict[str, float], best: dict[str, float]) -> None:
    table1, table2 = tables(seed, best)
    for stem, rows in (("table1_tonic", table1), ("table2_synapses", table2)):
        atomic_write_text(out / f"{stem}.csv", _csv(rows))
        atomic_write_text(out / f"{stem}.md", _markdown(rows))


def load_stage(path: Path):
    """A stage's optimizer result (pipeline.pso.PSOResult or pipeline.cmaes.CMAESResult) from its
    stage_<name>.json."""
    record_ = json.loads(Path(path).read_text())
    optimizer = record_.get("optimizer", "pso")
    return OPTIMIZERS[optimizer][1].from_dict(record_[optimizer])
