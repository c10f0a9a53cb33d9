"""The two-stage optimization of the study and its output files.

Stage 1 ("tonic") frees the three tonic currents of the gain neurons; stage 2 ("synapses") frees the seven
synapse groups' E_s and g_max (14 numbers), starting from stage 1's best. Each stage checkpoints after
every epoch and can be resumed; a stage whose result already exists in the output directory is not run
again when resuming.

Run identity: every stage's checkpoint and result carry its identity (:func:`stage_identity`): the
search problem (seed, bounds, fixed values), the PSO settings and a context of everything else that
determines the stage: the experiment, the cost, the backend, the design, the FMU's GUID and SHA-256, and
the digest of the stage's own sources (:func:`stage_sources`: the code this module runs, whichever command
runs it, so that the comparison can reuse the optimization's and the replication's runs). Resuming refuses
a checkpoint or a finished stage whose identity differs, naming what differs, so a result is never
continued or relabelled under other settings.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pipeline.cosim.master import ClosedLoop
from pipeline.cosim.runfiles import read_sealed_json, write_json, write_sealed_json
from pipeline.optim import cmaes, pso
from pipeline.optim.checkpoint import CheckpointMismatchError
from pipeline.optim.config import fingerprint, identity_differences
from pipeline.optim.problem import subproblem
from pipeline.optim.progress import EpochProgress
from pipeline.optim.pso import convergence_epoch
from pipeline.optimize.swarm_evaluator import SwarmEvaluator
from pipeline.run.files import atomic_write_text
from pipeline.run.interrupt import Interrupted
from pipeline.run.provenance import file_sha256, record
from pipeline.sources import GRAPH, sources_digest
from pipeline.study.balance import GAIN_NEURONS, STUDY_HILTS, STUDY_PSO, STUDY_SYNAPSE_NUMBERS, SYNAPSE_GROUPS
from pipeline.study.profile import OPTIMIZERS, Profile


class Optimizer(NamedTuple):
    """An optimizer of the stages: the same contract as pipeline.optim.pso.minimize, its result class, its run
    identity and its checkpoint reader."""

    minimize: Callable
    result: type
    run_identity: Callable
    load_checkpoint: Callable


#: the implementation of each of the profile's optimizers (pipeline.study.profile.OPTIMIZERS)
ENGINES = {
    "pso": Optimizer(pso.minimize, pso.PSOResult, pso.config.run_identity, pso.load_checkpoint),
    "cmaes": Optimizer(cmaes.minimize, cmaes.CMAESResult, cmaes.run_identity, cmaes.load_checkpoint),
}

assert tuple(ENGINES) == OPTIMIZERS

STAGES = {
    "tonic": tuple(f"{n}.I_tonic" for n in GAIN_NEURONS),
    "synapses": tuple(f"{g}.{f}" for g in SYNAPSE_GROUPS for f in ("E_s", "g_max")),
}


def stage_sources() -> tuple[Path, ...]:
    """The files whose contents can change a stage's result: this module's import closure and the data
    beside it (pipeline.sources), not the code of the commands that call it nor of unrelated steps."""
    return GRAPH.sources((__name__,))


def stage_sources_digest() -> str:
    return sources_digest(stage_sources())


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
    stop_when: str | None = None,
) -> dict:
    """Run the requested stages in order; write the result files; return the result record.

    stop_when (PSO only): None (every stage runs its epochs: the study's protocol) or "converged" (a stage
    stops at the epoch at which it has converged, pipeline.optim.pso.convergence_epoch); either way each
    stage's record gives the epoch at which it converged.

    `workers` processes evaluate the swarms (default: all cores); with `cluster` ("local" or a scheduler
    address) Dask workers do (SwarmEvaluator). `out` is created if needed; the commands hold it through
    pipeline.run.rundir.OutputFolder. An interruption raises pipeline.run.interrupt.Interrupted saying
    where."""
    if stop_when is not None and profile.optimizer != "pso":
        raise ValueError(
            f"stop_when={stop_when!r} is an option of the PSO; the profile's optimizer "
            f"{profile.optimizer!r} stops by its own criteria"
        )
    with ClosedLoop(fmu_path, profile.experiment, 1) as probe:
        spec = probe.network.spec
        names = spec.free_parameter_names()
        seed = spec.free_parameter_defaults()
        guid = probe.fmu.guid
        design = probe.design.to_dict()
    out.mkdir(parents=True, exist_ok=True)  # only once the FMU and the network load
    context = {
        "fmu_guid": guid,
        "fmu_sha256": file_sha256(fmu_path),
        "sources": stage_sources_digest(),
        "experiment": profile.experiment.to_dict(),
        "cost": profile.cost,
        "backend": profile.backend,
        "design": design,
    }

    def stage_problem(stage: str, start: np.ndarray):
        # the tonic currents on a log scale over [lo, hi] x their seeds (the study's fell by 3-10x), the
        # synapses in the +/- band around theirs (the study's changed by < 10 %)
        log_range = profile.tonic_range if stage == "tonic" else None
        return subproblem(
            names,
            start,
            STAGES[stage],
            band=profile.band,
            log_range=log_range,
            context=context | {"stage": stage, "log_range": list(log_range) if log_range else None},
        )

    current = seed.copy()
    stage_records = {}
    previous = _stage_files(out, "tonic")
    if "tonic" not in stages and previous["result"].is_file():  # stage 2 alone continues from stage 1's best
        tonic = stage_problem("tonic", seed).problem
        identity = stage_identity(tonic, profile.stage_config(tonic.n_dims))
        stage_records["tonic"], current = _finished_stage(previous, names, identity)
    where = "before the first stage started"
    with SwarmEvaluator(fmu_path, profile.experiment, workers, profile.backend, cluster) as evaluator:
        evaluation = evaluator.describe()
        try:
            seed_score = _score(evaluator, seed)
            for stage in stages:
                files = _stage_files(out, stage)
                sub = stage_problem(stage, current)
                config = profile.stage_config(sub.problem.n_dims)
                identity = stage_identity(sub.problem, config)
                if resume and files["result"].is_file():
                    done, best = _finished_stage(files, names, identity)
                    stopped = stop_when is not None and done.get("stopped_at") == stop_when
                    if done["epochs"] == config.n_epochs or stopped:
                        stage_records[stage], current = done, best
                        continue
                    # more (or fewer) epochs asked for: the checkpoint extends the stage, or refuses
                stage_started = time.perf_counter()
                report = _stage_progress(progress, stage)
                where = f"in stage {stage} before its first epoch was saved"
                try:
                    result = ENGINES[profile.optimizer].minimize(
                        sub.wrap(evaluator),
                        sub.problem,
                        config,
                        checkpoint=files["checkpoint"],
                        resume=resume and files["checkpoint"].is_file(),
                        progress=report,
                        **({} if stop_when is None else {"stop_when": stop_when}),
                    )
                except Interrupted:
                    where = (
                        _saved_epoch(profile.optimizer, files["checkpoint"], stage, config.n_epochs) or where
                    )
                    raise
                finally:
                    if isinstance(report, EpochProgress):
                        report.close()
                where = f"after stage {stage} finished, before its result was written"
                start_score = _score(evaluator, current)
                current = sub.expand(result.best_position)
                best_score = _score(evaluator, current)
                result.write_history_csv(files["history"])
                stage_records[stage] = {
                    # resuming trusts the stage's record and its history: both are sealed
                    "history_sha256": file_sha256(files["history"]),
                    "stage": stage,
                    "optimizer": profile.optimizer,
                    "free": list(STAGES[stage]),
                    "coordinates": "log" if sub.log_scale else "linear",
                    "identity": identity,
                    "fingerprint": fingerprint(identity),
                    "start_cost": start_score.get("cost"),
                    "start_terms": start_score,
                    "best_cost": result.best_cost,
                    "best_terms": best_score,
                    "best_full": dict(zip(names, map(float, current), strict=True)),
                    "epochs": result.epochs_completed,
                    "converged_epoch": convergence_epoch(result.history),
                    "stopped_at": stop_when if result.epochs_completed < config.n_epochs else None,
                    "evaluations": result.n_evaluations,
                    "penalized": result.n_penalized,
                    profile.optimizer: result.to_dict(),
                    # this invocation's time; a resumed stage reports only the part run after resuming
                    "wall_time_s": time.perf_counter() - stage_started,
                }
                write_sealed_json(files["result"], stage_records[stage])
                where = f"after stage {stage} (saved)"
        except Interrupted as exc:
            raise exc.at(where) from None
    best = dict(zip(names, map(float, current), strict=True))
    record_ = {
        "wall_time_s": sum(r.get("wall_time_s", 0.0) for r in stage_records.values()),
        "profile": profile.to_dict(),
        "design": design,
        "seed": profile.pso.rng_seed,
        "stages": {
            s: {k: v for k, v in r.items() if k not in (*ENGINES, "identity", "history_sha256")}
            for s, r in stage_records.items()
        },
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


def stage_identity(problem, config) -> dict:
    """Everything that determines a stage's result except its number of epochs (which may be raised to
    extend it): the identity its checkpoint is checked against (pipeline.optim.pso.config.run_identity, or
    pipeline.optim.cmaes.run_identity for a CMA-ES configuration)."""
    optimizer = "cmaes" if isinstance(config, cmaes.CMAESConfig) else "pso"
    return ENGINES[optimizer].run_identity(problem, config)


def _stage_progress(progress, stage: str):
    return (
        EpochProgress(f"optimize {stage}") if isinstance(progress, str) and progress == "auto" else progress
    )


def _saved_epoch(optimizer: str, checkpoint: Path, stage: str, n_epochs: int) -> str | None:
    """Where an interrupted stage stands, from its last checkpoint."""
    try:
        epochs = ENGINES[optimizer].load_checkpoint(checkpoint)[0].epochs_completed
    except (OSError, ValueError):
        return None
    return f"in stage {stage}: epoch {epochs} of {n_epochs} is saved"


def _finished_stage(files: dict[str, Path], names, identity: dict) -> tuple[dict, np.ndarray]:
    """A finished stage's record and its best full parameter vector, if it belongs to this run and neither
    it nor its history was changed after it was written."""
    path, history = files["result"], files["history"]
    try:
        done = read_sealed_json(path)
    except ValueError as exc:
        raise CheckpointMismatchError(f"{exc}; it cannot be resumed: start afresh with --force") from None
    if not history.is_file() or file_sha256(history) != done.get("history_sha256"):
        raise CheckpointMismatchError(
            f"{history} is missing or was modified after stage {path.stem} wrote it; it cannot be resumed: "
            "start afresh with --force"
        )
    found = done.get("identity")
    if found is None:
        raise CheckpointMismatchError(
            f"{path} records no run identity (written by an older version): it cannot be told apart from "
            "another run's stage; start afresh"
        )
    if found != identity:
        diffs = "; ".join(identity_differences(identity, found, found_label="finished stage"))
        raise CheckpointMismatchError(
            f"{path} belongs to a different run (fingerprint {fingerprint(found)[:12]}, this run "
            f"{fingerprint(identity)[:12]}): {diffs}"
        )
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
    """A stage's optimizer result (pipeline.optim.pso.PSOResult or pipeline.optim.cmaes.CMAESResult) from its
    stage_<name>.json."""
    record_ = json.loads(Path(path).read_text())
    optimizer = record_.get("optimizer", "pso")
    return ENGINES[optimizer].result.from_dict(record_[optimizer])


def evaluations(folders) -> dict[str, dict | None]:
    """Where the evaluations of finished optimizations ran (each result.json's provenance.evaluation: this
    process, local processes or a Dask cluster), by folder: the provenance of a result read from them."""
    return {
        str(folder): json.loads((Path(folder) / "result.json").read_text())["provenance"].get("evaluation")
        for folder in folders
    }
