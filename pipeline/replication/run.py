"""Run the scorecard's controllers through the FMU and judge the study's claims (docs/replication.md).

The passive body, the study's Hilts values and its PSO values run at the experiment's own steps on the
compiled path (the FMU's binary stepped by the master's loop in C, tested equal to the Python master).
Our PSO is read from finished optimization folders (`python -m pipeline optimize`, one per seed): each
folder's best parameters are re-simulated here, and the seeds' spread and the cost's sensitivity around the
best are reported (identifiability).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from pipeline.cosim.compiled import CompiledClosedLoop
from pipeline.cosim.master import TRAJECTORY_COLUMNS, ClosedLoop
from pipeline.replication import heldout
from pipeline.replication.scorecard import (
    CONTROLLERS,
    Claim,
    PsoEvidence,
    RunEvidence,
    coactivation_claim,
    score_claims,
    tracking_claim,
)
from pipeline.replication.screening import reading_point
from pipeline.study.balance import GAIN_NEURONS, STUDY_HILTS, STUDY_PSO
from pipeline.study.experiment import Experiment
from pipeline.study.readings import get_reading

#: Identifiability: a parameter is "pinned" when moving it by this fraction of its search range (either way)
#: raises the cost by at least PINNED_COST_RISE (relative)
PROBE_STEP = 0.1
PINNED_COST_RISE = 0.01


def _run(loop: ClosedLoop, X: np.ndarray) -> list[tuple[dict, dict]]:
    """(columns, score dict) of each parameter set; a failed run raises with the FMU's reason."""
    trajectories = loop.run(X)
    for i, failure in enumerate(trajectories.failures):
        if failure is not None:
            raise RuntimeError(f"run {i} failed at t = {failure.time_s:.3f} s: {failure.message}")
    return [(trajectories.run(i), s.to_dict()) for i, s in enumerate(loop.score(trajectories))]


def read_optimization(folder: Path, names: list[str], experiment: Experiment, design: dict) -> dict:
    """A finished optimization folder's seed, best parameters and PSO seed, checked against this reading
    and the network design it resolves to (`design`, BalanceDesign.to_dict())."""
    path = Path(folder) / "result.json"
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(
            f"{path} does not exist: run python -m pipeline optimize --out {folder} first"
        ) from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from exc
    ran = record["profile"]["base_experiment"]
    for key in ("reading", "design", "plant", "platform", "duration_s"):
        mine = experiment.to_dict()[key]
        if ran.get(key) != json.loads(json.dumps(mine)):
            raise ValueError(
                f"{path} was optimized with {key} = {ran.get(key)!r}, but this scorecard runs "
                f"{key} = {mine!r}"
            )
    if "design" in record and record["design"] != json.loads(json.dumps(design)):
        changed = sorted(k for k in design if record["design"].get(k) != design[k])
        raise ValueError(f"{path} was optimized with another network design (differs in {changed})")
    missing = sorted(set(names) - set(record["best_parameters"]))
    if missing:
        raise ValueError(f"{path}: best_parameters lacks {missing}")
    return {
        "folder": str(folder),
        "pso_seed": record["seed"],
        "seed_parameters": record["seed_parameters"],
        "best_parameters": record["best_parameters"],
        "search_cost": record["stages"][list(record["stages"])[-1]]["best_cost"],
        "profile": record["profile"],
    }


def identifiability(
    fmu_path: Path, experiment: Experiment, best: np.ndarray, names: list[str], bounds: dict
) -> list[dict]:
    """For each free parameter: the cost after moving it by +/- PROBE_STEP of its search range (log ranges on
    the log scale), and whether that pins it (PINNED_COST_RISE)."""
    rows = []
    X = [best]
    for name in names:
        lo, hi, scale = bounds[name]
        i = names.index(name)
        for sign in (-1.0, 1.0):
            x = best.copy()
            if scale == "log":
                step = sign * PROBE_STEP * np.log(hi / lo)
                x[i] = float(np.exp(np.clip(np.log(x[i]) + step, np.log(lo), np.log(hi))))
            else:
                x[i] = float(np.clip(x[i] + sign * PROBE_STEP * (hi - lo), lo, hi))
            X.append(x)
    with CompiledClosedLoop(fmu_path, experiment, len(X)) as loop:
        costs = [s["cost"] for _, s in _run(loop, np.array(X))]
    base = costs[0]
    for k, name in enumerate(names):
        down, up = costs[1 + 2 * k], costs[2 + 2 * k]
        rise = min(down, up) / base - 1.0
        rows.append(
            {
                "parameter": name,
                "cost_down": down,
                "cost_up": up,
                "smallest_rise": rise,
                "pinned": bool(rise >= PINNED_COST_RISE),
            }
        )
    return rows


def search_bounds(profile: dict, seed: dict[str, float]) -> dict[str, tuple[float, float, str]]:
    """The optimization's search range of each free parameter, from its recorded profile."""
    low, high = profile["tonic_range"]
    band = profile["band"]
    bounds = {}
    for name, value in seed.items():
        if name.endswith(".I_tonic"):
            bounds[name] = (value * low, value * high, "log")
        else:
            a, b = value * (1 - band), value * (1 + band)
            bounds[name] = (min(a, b), max(a, b), "linear")
    return bounds


def replicate(experiment: Experiment, fmu_path: Path, optimizations: list[Path]) -> dict:
    """Run the scorecard: the three study controllers, our PSO from `optimizations`, the claims."""
    window = (experiment.cost.window_start_s, experiment.cost.window_end_s)
    omega = experiment.platform.angular_frequency_rad_s
    passive = dataclasses.replace(experiment, controller="passive")
    with CompiledClosedLoop(fmu_path, passive, 1) as loop:
        (passive_run,) = _run(loop, None)
        names = loop.network.spec.free_parameter_names()
        design = loop.design.to_dict()
        plant_constants = loop.plant_constants.__dict__
        t_max = loop.t_max
    opts = [read_optimization(folder, names, experiment, design) for folder in optimizations]
    sets = {"study_hilts": [STUDY_HILTS[n] for n in names], "study_pso": [STUDY_PSO[n] for n in names]}
    sets |= {f"ours_seed{o['pso_seed']}": [o["best_parameters"][n] for n in names] for o in opts}
    grid = [f"grid_{name}_x{factor:g}" for name, factor, _ in heldout.local_grid()]
    sets |= {
        label: [values[n] for n in names]
        for label, (_, _, values) in zip(grid, heldout.local_grid(), strict=True)
    }
    labels = list(sets)
    with CompiledClosedLoop(fmu_path, experiment, len(labels)) as loop:
        results = dict(zip(labels, _run(loop, np.array([sets[k] for k in labels])), strict=True))
    # quiet stance: the study's values without platform motion, for their tonic tension
    quiet = dataclasses.replace(
        experiment, platform=dataclasses.replace(experiment.platform, amplitude_deg=0.0)
    )
    with CompiledClosedLoop(fmu_path, quiet, len(heldout.STUDY_RUNS)) as loop:
        quiet_runs = dict(
            zip(heldout.STUDY_RUNS, _run(loop, np.array([sets[k] for k in heldout.STUDY_RUNS])), strict=True)
        )
    runs = {"passive": passive_run, **{k: results[k] for k in ("study_hilts", "study_pso")}}
    seeds = {k: v for k, v in results.items() if k.startswith("ours_")}
    best_label = min(seeds, key=lambda k: seeds[k][1]["cost"]) if seeds else None
    our_pso = None
    seed_rows = []
    for o in opts:
        label = f"ours_seed{o['pso_seed']}"
        cost = results[label][1]["cost"]
        tonic = {f"{g}.I_tonic": o["best_parameters"][f"{g}.I_tonic"] for g in GAIN_NEURONS}
        seed_tonic = {k: o["seed_parameters"][k] for k in tonic}
        seed_rows.append(
            {
                "pso_seed": o["pso_seed"],
                "folder": o["folder"],
                "cost": cost,
                "search_cost": o["search_cost"],
                "tonic_ratio": {k: tonic[k] / seed_tonic[k] for k in tonic},
                "all_tonic_decrease": all(tonic[k] < seed_tonic[k] for k in tonic),
                "parameters": o["best_parameters"],
            }
        )
        if label == best_label:
            our_pso = PsoEvidence(
                seed_tonic,
                tonic,
                cost,
                label=f"best of {len(opts)} seed{'s' if len(opts) > 1 else ''} (seed {o['pso_seed']})",
            )
    pinned = []
    if best_label is not None:
        runs["our_pso"] = seeds[best_label]
        best_opt = next(o for o in opts if f"ours_seed{o['pso_seed']}" == best_label)
        pinned = identifiability(
            fmu_path,
            experiment,
            np.array(sets[best_label]),
            names,
            search_bounds(best_opt["profile"], best_opt["seed_parameters"]),
        )
    evidence = {k: _evidence(*run) for k, run in runs.items()}
    claims = score_claims(evidence, window, omega, our_pso)
    ranked = sorted(opts, key=lambda o: results[f"ours_seed{o['pso_seed']}"][1]["cost"])
    quiet_tension = {
        k: heldout.quiet_stance_tension(_evidence(*run), window, plant_constants["max_tension_N"])
        for k, run in quiet_runs.items()
    }
    held_out = heldout.score_held_out(
        evidence, window, omega, [results[g][1]["cost"] for g in grid], ranked, quiet_tension
    )
    record = {
        "reading": get_reading(experiment.reading).to_dict()
        | {"values": reading_point(experiment, fmu_path)},
        "design": design,
        "plant": experiment.plant_values(),
        "plant_constants": plant_constants,
        "t_max_N": t_max,
        "experiment": experiment.to_dict(),
        "claims": [c.to_dict() for c in claims],
        "passed": sum(c.passed for c in claims),
        "total": len(claims),
        "held_out": [c.to_dict() for c in held_out],
        "held_out_passed": sum(c.passed for c in held_out),
        "held_out_total": len(held_out),
        "runs": {k: {"controller": CONTROLLERS[k], **s} for k, (_, s) in runs.items()},
        "seeds": _seed_summary(seed_rows, names),
        "identifiability": pinned,
    }
    return {
        "record": record,
        "runs": {k: cols for k, (cols, _) in runs.items()},
        "claims": claims,
        "held_out": held_out,
    }


def score_design(experiment: Experiment, fmu_path: Path, free: np.ndarray) -> list[Claim]:
    """Rows 3 and 4 of the scorecard (tracking and co-activation) for one design on the experiment's
    sinusoid: how a design tuned to anything else (the fit to people) fares at the study's own task."""
    window = (experiment.cost.window_start_s, experiment.cost.window_end_s)
    with CompiledClosedLoop(fmu_path, experiment, 1) as loop:
        (run,) = _run(loop, np.atleast_2d(free))
    evidence = _evidence(*run)
    return [tracking_claim(evidence, "fitted"), coactivation_claim(evidence, window, "fitted")]


def _evidence(columns: dict, score: dict) -> RunEvidence:
    return RunEvidence(
        columns, score["cost"], score["rms_tracking_error_deg"], score["phase_lag_deg"], score["e_rough"]
    )


def _seed_summary(rows: list[dict], names: list[str]) -> dict:
    """The multi-seed spread: best costs, and each parameter's spread across seeds."""
    if not rows:
        return {"n": 0}
    costs = np.array([r["cost"] for r in rows])
    values = np.array([[r["parameters"][n] for n in names] for r in rows])
    spread = {
        n: {
            "min": float(values[:, j].min()),
            "max": float(values[:, j].max()),
            "relative_spread": float(np.ptp(values[:, j]) / max(abs(np.median(values[:, j])), 1e-12)),
        }
        for j, n in enumerate(names)
    }
    return {
        "n": len(rows),
        "runs": rows,
        "cost_min": float(costs.min()),
        "cost_median": float(np.median(costs)),
        "cost_max": float(costs.max()),
        "all_tonic_decrease": sum(r["all_tonic_decrease"] for r in rows),
        "parameter_spread": spread,
    }


def write(result: dict, out: Path) -> None:
    """scorecard.json, scorecard.md, runs/<name>/trajectory.csv, and the comparison figures."""
    from pipeline.cosim import figures
    from pipeline.cosim.runfiles import write_json, write_trajectory_csv
    from pipeline.replication.scorecard import markdown
    from pipeline.run.files import atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "scorecard.json", result["record"])
    claims: list[Claim] = result["claims"]
    atomic_write_text(
        out / "scorecard.md",
        markdown(claims)
        + "\n## Held-out rows (fixed before any further search)\n\n"
        + markdown(result["held_out"]),
    )
    for name, columns in result["runs"].items():
        (out / "runs" / name).mkdir(parents=True, exist_ok=True)
        write_trajectory_csv(out / "runs" / name / "trajectory.csv", columns, TRAJECTORY_COLUMNS)
    labels = {
        "passive": "no actuation (2)",
        "study_hilts": "study Hilts values (3)",
        "study_pso": "study PSO values (4)",
        "our_pso": "our PSO",
    }
    figures.save(
        figures.orientation_figure(
            {labels[k]: v for k, v in result["runs"].items()},
            title="Fig. 3 replicated: the study's own values through our network",
        ),
        out / "fig3_replication",
    )
    figures.save(
        figures.tension_figure(result["runs"]["study_pso"], title="Fig. 4 replicated: study PSO values"),
        out / "fig4_study_pso",
    )


def side_by_side(cards: dict[str, dict]) -> dict:
    """The scorecards of several readings (name -> scorecard record) as one table: every row, original and
    held out, with each reading's result, and a headline saying which rows hold under which readings."""
    names = list(cards)

    def rows(key: str) -> list[dict]:
        by_reading = {n: {c["id"]: c for c in cards[n][key]} for n in names}
        return [
            {
                "id": c["id"],
                "quote": c["quote"],
                "metric": c["metric"],
                "readings": {
                    n: {"passed": by_reading[n][c["id"]]["passed"], "value": by_reading[n][c["id"]]["value"]}
                    for n in names
                },
            }
            for c in cards[names[0]][key]
        ]

    table = {"readings": names, "claims": rows("claims"), "held_out": rows("held_out")}
    table["passed"] = {n: cards[n]["passed"] for n in names}
    table["held_out_passed"] = {n: cards[n]["held_out_passed"] for n in names}
    table["total"], table["held_out_total"] = len(table["claims"]), len(table["held_out"])
    table["headline"] = _headline(names, table["claims"] + table["held_out"])
    return table


def _headline(names: list[str], rows: list[dict]) -> str:
    groups: dict[tuple[str, ...], list[str]] = {}
    for row in rows:
        holding = tuple(n for n in names if row["readings"][n]["passed"])
        groups.setdefault(holding, []).append(row["id"])

    def under(holding: tuple[str, ...]) -> str:
        if not holding:
            return "under no reading"
        if len(holding) == len(names) > 1:
            return "under every reading"
        return "only under " + " and ".join(holding) if len(names) > 1 else f"under {holding[0]}"

    ordered = sorted(groups, key=lambda h: (-len(h), [names.index(n) for n in h]))
    return (
        "; ".join(
            f"{', '.join(groups[h])} {'holds' if len(groups[h]) == 1 else 'hold'} {under(h)}" for h in ordered
        )
        + "."
    )


def side_by_side_markdown(table: dict) -> str:
    names = table["readings"]
    lines = [table["headline"], ""]
    for title, key in (("The study's claims", "claims"), ("Held-out rows", "held_out")):
        lines += [f"## {title}", "", "| row | metric | " + " | ".join(names) + " |"]
        lines.append("|---|---|" + "---|" * len(names))
        for row in table[key]:
            cells = [
                f"{'pass' if row['readings'][n]['passed'] else 'FAIL'}: {row['readings'][n]['value']}"
                for n in names
            ]
            lines.append(f"| {row['id']} | {row['metric']} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
