"""PSO against CMA-ES on equal evaluation budgets: the runs, their statistics, the figures.

Every run is a full two-stage optimization (pipeline.optimize.run) of the profile, with one optimizer, one
seed and one budget: the profile's own (the study's 20 x (200 + 1) evaluations per stage in the paper
profile) and fractions of it (a quarter: 20 x (50 + 1)). The PSO's budget is particles x (epochs + 1);
CMA-ES gets as many whole generations as fit in it (pipeline.optim.cmaes.budget_epochs), never more. Runs that
exist already (an optimize folder of the same profile, optimizer, seed and budget, such as the pipeline's
own PSO runs) are reused, the others resumed or started.

Measured per run and stage, from the stage's history (the best cost after each epoch): the final best cost,
the evaluations needed to come within 1 % of the final best, and where the best parameters lie in their
search box. Over seeds: the distribution of the final cost (and a Mann-Whitney U test between the
optimizers), the median and range of the convergence curves, and the spread of the best parameters.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import mannwhitneyu  # noqa: E402

from pipeline.cosim.runfiles import write_json  # noqa: E402
from pipeline.optimize.cli import RESUMABLE  # noqa: E402
from pipeline.optimize.resources import prepare_run  # noqa: E402
from pipeline.optimize.run import STAGES, evaluations, load_stage, run_optimization  # noqa: E402
from pipeline.run.files import atomic_write_figure, atomic_write_text  # noqa: E402
from pipeline.run.provenance import record as provenance  # noqa: E402
from pipeline.run.rundir import OutputFolder  # noqa: E402
from pipeline.study.profile import OPTIMIZERS, Profile, load_profile  # noqa: E402

#: "within 1 % of the final best": the first epoch whose best cost is at most (1 + this) x the final best
WITHIN = 0.01
LABELS = {"pso": "PSO (study variant)", "cmaes": "CMA-ES (pycma)"}
COLORS = {"pso": "tab:blue", "cmaes": "tab:orange"}


@dataclasses.dataclass(frozen=True, eq=False)
class Run:
    """One optimization of the comparison: optimizer, seed, budget (a fraction of the profile's epochs)."""

    optimizer: str
    seed: int
    fraction: float
    profile: Profile

    @property
    def budget(self) -> str:
        return budget_label(self.fraction)

    def folder(self, out: Path) -> Path:
        return out / "runs" / self.budget / self.optimizer / f"seed_{self.seed}"


def budget_label(fraction: float) -> str:
    return "full" if fraction == 1.0 else f"{fraction:g}x"


def plan(profile_name, seeds: int | None = None, fractions=None) -> list[Run]:
    """The comparison's runs: each optimizer x the profile's seeds x budgets ([comparison] section)."""
    base = load_profile(profile_name)
    settings = base.comparison
    seeds = seeds if seeds is not None else settings["seeds"]
    fractions = fractions if fractions is not None else settings["budgets"]
    runs = []
    for fraction in fractions:
        for optimizer in OPTIMIZERS:
            for seed in range(base.pso.rng_seed, base.pso.rng_seed + seeds):
                profile = load_profile(profile_name, seed=seed, optimizer=optimizer)
                epochs = max(round(profile.pso.n_epochs * fraction), 0)
                profile = dataclasses.replace(profile, pso=dataclasses.replace(profile.pso, n_epochs=epochs))
                runs.append(Run(optimizer, seed, fraction, profile))
    return runs


def _finished(folder: Path) -> dict | None:
    path = folder / "result.json"
    return json.loads(path.read_text()) if path.is_file() else None


#: profile sections that set up other commands, not the optimization a folder holds
_NOT_THE_RUN = ("comparison", "replication")


def _settings(profile: dict) -> dict:
    """A profile's settings as they bear on one optimization: without the files they were read from (a
    run made in another checkout is the same run) and without the sections of other commands."""
    return {
        k: _settings(v) if isinstance(v, dict) else v
        for k, v in profile.items()
        if k != "source" and k not in _NOT_THE_RUN
    }


def _matches(result: dict, profile: Profile) -> bool:
    """A finished optimize folder is this run: the same profile in every setting of the optimization."""
    found = _settings(result["profile"])
    # through JSON, as the folder's result.json was written: tuples become lists
    wanted = _settings(json.loads(json.dumps(profile.to_dict())))
    found.setdefault("optimizer", "pso")  # folders written before the optimizer was recorded
    found.setdefault("cmaes", wanted["cmaes"])
    return found == wanted and set(result["stages"]) == set(STAGES)


def reusable(paths) -> list[Path]:
    """Optimize folders among `paths`: each path is one, or a folder of them (seed_<k>/ ...)."""
    found = []
    for path in map(Path, paths):
        if (path / "result.json").is_file():
            found.append(path)
        elif path.is_dir():
            found += sorted(p for p in path.iterdir() if (p / "result.json").is_file())
    return found


def run_all(
    runs: list[Run], fmu: Path, out: Path, workers=None, reuse=(), progress="auto", cluster=None
) -> dict[Run, Path]:
    """Each run's optimize folder: a reused one, or out/runs/<budget>/<optimizer>/seed_<k> (resumed), run
    on `workers` local processes or on the Dask `cluster`."""
    candidates = [(p, _finished(p)) for p in reusable(reuse)]
    folders = {}
    for run in runs:
        match = next((p for p, r in candidates if _matches(r, run.profile)), None)
        if match is not None:
            folders[run] = match
            continue
        folder = run.folder(out)
        done = _finished(folder)
        if done is None or not _matches(done, run.profile):
            # under the optimize command's folder rules: locked while it runs, resumed where it stopped
            n_workers = prepare_run(run.profile, workers, len(STAGES), cluster)
            with OutputFolder(folder, "optimize", resume=True, keep_on_failure=RESUMABLE) as held:
                run_optimization(
                    run.profile,
                    fmu,
                    held.path,
                    workers=n_workers,
                    resume=True,
                    progress=progress,
                    cluster=cluster,
                )
        folders[run] = folder
    return folders


def evaluations_to_within(best: np.ndarray, per_epoch: int, within: float = WITHIN) -> int:
    """Evaluations until the best-so-far cost (one value per epoch of `per_epoch` evaluations) first comes
    within `within` (a fraction) of its final value; costs are non-negative."""
    best = np.asarray(best, dtype=float)
    reached = int(np.argmax(best <= best[-1] * (1 + within)))
    return per_epoch * (reached + 1)


def _stage_measures(folder: Path, stage: str) -> dict:
    result = load_stage(folder / f"stage_{stage}.json")
    best = result.history_array("best_cost")
    per_epoch = result.n_evaluations // len(best)
    evaluations = per_epoch * (np.arange(len(best)) + 1)
    final = float(best[-1])
    problem = result.problem
    position = (result.best_position - problem.lower) / (problem.upper - problem.lower)
    return {
        "best_cost": final,
        "evaluations": int(result.n_evaluations),
        "evaluations_to_1_percent": evaluations_to_within(best, per_epoch),
        "curve": {"evaluations": evaluations.tolist(), "best_cost": best.tolist()},
        "box_position": dict(zip(problem.names, position.tolist(), strict=True)),
        "stopped_by": sorted(getattr(result, "stop", {}) or {}),
    }


def measure(folders: dict[Run, Path]) -> dict:
    """Per budget and optimizer: every seed's measures and their summary over seeds."""
    groups: dict[str, dict[str, list]] = {}
    for run, folder in folders.items():
        result = _finished(folder)
        entry = {
            "seed": run.seed,
            "folder": str(folder),
            "cost": result["stages"]["synapses"]["best_cost"],
            "parameters": result["best_parameters"],
            "stages": {stage: _stage_measures(folder, stage) for stage in STAGES},
        }
        groups.setdefault(run.budget, {}).setdefault(run.optimizer, []).append(entry)
    summary = {}
    for budget, by_optimizer in groups.items():
        summary[budget] = {}
        for optimizer, entries in by_optimizer.items():
            costs = np.array([e["cost"] for e in entries])
            names = list(entries[0]["parameters"])
            values = np.array([[e["parameters"][n] for n in names] for e in entries])
            median = np.median(values, axis=0)
            spread = (values.max(axis=0) - values.min(axis=0)) / np.abs(median)
            summary[budget][optimizer] = {
                "seeds": [e["seed"] for e in entries],
                "cost": _distribution(costs),
                "stages": {
                    stage: {
                        "best_cost": _distribution([e["stages"][stage]["best_cost"] for e in entries]),
                        # the most any seed used (a CMA-ES run that converged stops early)
                        "evaluations": max(e["stages"][stage]["evaluations"] for e in entries),
                        "stopped_early": sum(bool(e["stages"][stage]["stopped_by"]) for e in entries),
                        "evaluations_to_1_percent": _distribution(
                            [e["stages"][stage]["evaluations_to_1_percent"] for e in entries]
                        ),
                        "on_a_bound": _on_bound_share(entries, stage),
                    }
                    for stage in STAGES
                },
                "parameter_spread": dict(zip(names, spread.tolist(), strict=True)),
                "runs": entries,
            }
        if set(OPTIMIZERS) <= set(by_optimizer):
            a, b = (np.array([e["cost"] for e in by_optimizer[o]]) for o in OPTIMIZERS)
            summary[budget]["mann_whitney_p"] = float(mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return summary


def _distribution(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {
        "n": int(values.size),
        "min": float(values.min()),
        "median": float(np.median(values)),
        "max": float(values.max()),
        "mean": float(values.mean()),
        "values": values.tolist(),
    }


def _on_bound_share(entries, stage: str, tolerance=1e-3) -> float:
    """Share of the stage's best parameters (over seeds) within 0.1 % of the box width of a bound."""
    positions = [v for e in entries for v in e["stages"][stage]["box_position"].values()]
    return float(np.mean([min(p, 1 - p) <= tolerance for p in positions]))


def verdict(summary: dict, significance: float = 0.05) -> str:
    """What the final costs say, one sentence per budget (from the numbers only): which optimizer is better
    where the Mann-Whitney test finds a difference at `significance`, otherwise that none is detectable."""
    sentences = []
    for budget, groups in summary.items():
        if not set(OPTIMIZERS) <= set(groups):
            continue
        pso, cma = (groups[o]["cost"]["median"] for o in OPTIMIZERS)
        p, n = groups["mann_whitney_p"], groups["pso"]["cost"]["n"]
        numbers = (
            f"median final cost {pso:.4g} PSO, {cma:.4g} CMA-ES over {n} seeds; Mann-Whitney p = {p:.2g}"
        )
        if p < significance:
            winner = LABELS["cmaes" if cma < pso else "pso"]
            # the size beside the significance: a clear order can still be a small difference
            margin = f"{100 * abs(pso - cma) / max(pso, cma):.2g} % of the cost"
            sentences.append(f"{budget} budget: {winner} is better, by {margin} ({numbers})")
        else:
            level = f"{100 * significance:g} %"
            sentences.append(f"{budget} budget: no difference detectable at {level} ({numbers})")
    return "; ".join(sentences) + "." if sentences else "no budget has runs of both optimizers."


def figures(summary: dict, out: Path) -> list[Path]:
    """convergence.png (median and range over seeds), costs.png (final costs), parameters.png (where the
    best parameters lie in their boxes, full budget)."""
    budgets = list(summary)
    fig, axes = plt.subplots(
        len(budgets), len(STAGES), figsize=(10, 3.2 * len(budgets)), layout="constrained", squeeze=False
    )
    for row, budget in zip(axes, budgets, strict=True):
        for ax, stage in zip(row, STAGES, strict=True):
            for optimizer in OPTIMIZERS:
                entries = summary[budget].get(optimizer, {}).get("runs", [])
                if not entries:
                    continue
                x, band = curves_band([e["stages"][stage]["curve"] for e in entries])
                ax.fill_between(x, band[0], band[2], color=COLORS[optimizer], alpha=0.25, lw=0)
                ax.plot(x, band[1], color=COLORS[optimizer], lw=1.5, label=f"{LABELS[optimizer]}, median")
            ax.set(xlabel="evaluations", ylabel="best cost", title=f"{budget} budget, stage {stage}")
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7, title="band: min-max over seeds", title_fontsize=7)
    paths = [_save(fig, out / "convergence.png")]

    fig, ax = plt.subplots(figsize=(6, 3.4), layout="constrained")
    ticks = []
    for i, budget in enumerate(budgets):
        for j, optimizer in enumerate(OPTIMIZERS):
            if optimizer not in summary[budget]:
                continue
            values = summary[budget][optimizer]["cost"]["values"]
            x = 3 * i + j
            ax.scatter(np.full(len(values), x), values, color=COLORS[optimizer], zorder=3)
            ax.hlines(np.median(values), x - 0.3, x + 0.3, color="k", lw=1)
            ticks.append((x, f"{optimizer}\n{budget}"))
    ax.set_xticks([t for t, _ in ticks], [label for _, label in ticks])
    ax.set(ylabel="final best cost (stage 2)", title="Final cost per seed (line: median)")
    ax.grid(alpha=0.3, axis="y")
    paths.append(_save(fig, out / "costs.png"))

    full = summary.get("full", summary[budgets[0]])
    fig, ax = plt.subplots(figsize=(10, 3.6), layout="constrained")
    names = None
    for j, optimizer in enumerate(OPTIMIZERS):
        for entry in full.get(optimizer, {}).get("runs", []):
            positions = {k: v for s in STAGES for k, v in entry["stages"][s]["box_position"].items()}
            names = list(positions)
            x = np.arange(len(names)) + (j - 0.5) * 0.3
            ax.scatter(x, list(positions.values()), s=14, color=COLORS[optimizer], alpha=0.8)
        ax.scatter([], [], color=COLORS[optimizer], label=LABELS[optimizer])
    if names:
        ax.set_xticks(np.arange(len(names)), names, rotation=60, ha="right", fontsize=7)
    ax.set(ylabel="position in its search box", ylim=(-0.05, 1.05), title="Best parameters, every seed")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.axhline(1, color="0.5", lw=0.8)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    paths.append(_save(fig, out / "parameters.png"))
    return paths


def curves_band(curves: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Best-so-far curves on one evaluation grid (each held constant between its epochs): (x, [min,
    median, max])."""
    x = np.unique(np.concatenate([c["evaluations"] for c in curves]))
    held = []
    for c in curves:
        index = np.searchsorted(c["evaluations"], x, side="right") - 1
        values = np.asarray(c["best_cost"])[np.clip(index, 0, None)]
        held.append(np.where(index >= 0, values, np.nan))
    held = np.array(held)
    return x, np.array([np.nanmin(held, 0), np.nanmedian(held, 0), np.nanmax(held, 0)])


def _save(fig, path: Path) -> Path:
    atomic_write_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


TABLE_HEADER = (
    "budget (PSO particles × epochs)",
    "optimizer",
    "seeds",
    "final cost: median (range)",
    "evaluations per stage: tonic, synapses",
    "evaluations to within 1 % of the final best (median)",
    "best parameters on a bound",
    "largest spread of a best parameter over seeds",
)


def table_rows(record: dict) -> list[list[str]]:
    """The comparison table's rows (plain text): per budget and optimizer, then the budget's test."""
    rows = []
    for budget, groups in record["summary"].items():
        size = record["budgets"][budget]
        for optimizer in OPTIMIZERS:
            if optimizer not in groups:
                continue
            g = groups[optimizer]
            cost, stages = g["cost"], g["stages"]
            name, spread = max(g["parameter_spread"].items(), key=lambda kv: kv[1])
            rows.append(
                [
                    f"{budget} ({size['pso_particles']} × {size['pso_epochs']})",
                    LABELS[optimizer],
                    str(cost["n"]),
                    f"{cost['median']:.4g} ({cost['min']:.4g}–{cost['max']:.4g})",
                    ", ".join(str(stages[s]["evaluations"]) for s in STAGES),
                    ", ".join(f"{stages[s]['evaluations_to_1_percent']['median']:.0f}" for s in STAGES),
                    ", ".join(f"{100 * stages[s]['on_a_bound']:.0f} %" for s in STAGES),
                    f"{100 * spread:.0f} % ({name})",
                ]
            )
        if "mann_whitney_p" in groups:
            rows.append(
                [budget, "Mann–Whitney U, final costs", "", f"p = {groups['mann_whitney_p']:.2g}"] + [""] * 4
            )
    return rows


def markdown(record: dict) -> str:
    """The comparison table as Markdown, and the verdict."""
    lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER)]
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(record)]
    return "\n".join(lines) + f"\n\n{record['verdict']}\n"


def compare(
    profile_name, fmu: Path, out: Path, workers=None, reuse=(), seeds=None, fractions=None, cluster=None
) -> dict:
    """Run (or reuse) every run of the comparison (on `workers` local processes or on the Dask `cluster`)
    and write out/comparison.{json,md} and the figures."""
    runs = plan(profile_name, seeds, fractions)
    folders = run_all(runs, fmu, out, workers, reuse, cluster=cluster)
    summary = measure(folders)
    record = {
        "profile": profile_name,
        "within": WITHIN,
        "budgets": {
            budget_label(r.fraction): {
                "pso_particles": r.profile.pso.n_particles,
                "pso_epochs": r.profile.pso.n_epochs,
                "evaluations_per_stage": r.profile.pso.n_particles * (r.profile.pso.n_epochs + 1),
            }
            for r in runs
        },
        "cmaes": dataclasses.asdict(runs[0].profile.cmaes),
        "summary": summary,
        "verdict": verdict(summary),
        "provenance": provenance({"fmu": fmu}, evaluation=evaluations(folders.values())),
    }
    out.mkdir(parents=True, exist_ok=True)
    figures(summary, out)
    atomic_write_text(out / "comparison.md", markdown(record))
    write_json(out / "comparison.json", record)
    return record
