"""The pipeline's report: one self-contained HTML page and results.json with the headline numbers.

It reads what the pipeline's steps wrote into a run directory, each step's folder as the manifest
(pipeline.manifest) lays it out (nothing is recomputed here except the figures, which are drawn from the
recorded data), and whether each result is current for today's inputs:

    runs/{passive,fsa,pso,pso_coactivation}/   trajectory.csv, summary.json      (python -m pipeline simulate)
    opt/, opt_coactivation/                    result.json, history.csv, tables  (python -m pipeline optimize)
    analysis_{pre,post,study}/                 comparison.json, protocol.json, icfit.json, bode_*.png, ...
                                               Peterka's protocol               (python -m analysis frequency)
    network.svg                                the wiring diagram                (python -m pipeline network)
    replication/, screening/                   scorecard.json, sensitivity.json  (replicate, screen)
    optimizers/                                comparison.json, figures          (compare-optimizers)
    check/accuracy.json                        the FMU's accuracy                (python -m fmu accuracy)

Figures are embedded (PNG as data URIs, the diagram as inline SVG), so the page opens without a server.
"""

from __future__ import annotations

import csv
import math
import re
import time
from importlib.metadata import metadata
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from jinja2 import Environment, FileSystemLoader, StrictUndefined  # noqa: E402
from markupsafe import Markup, escape  # noqa: E402

from analysis import report_animation, report_optimizers, report_replication, report_subject  # noqa: E402
from analysis.report_frequency import frequency_report  # noqa: E402
from analysis.report_images import figure_uri, png_file_uri  # noqa: E402
from fmu.paths import checkout_root  # noqa: E402
from pipeline.cosim import figures  # noqa: E402
from pipeline.cosim.runfiles import write_json  # noqa: E402
from pipeline.manifest import ABLATION_STEPS, STEPS, folder, status  # noqa: E402
from pipeline.run.files import atomic_write_text, read_json  # noqa: E402
from pipeline.study.cost import formula  # noqa: E402
from pipeline.study.experiment import Cost  # noqa: E402

#: the page's template and stylesheet (package data), apart from the code that gathers what they show
TEMPLATES = Environment(
    loader=FileSystemLoader(Path(__file__).resolve().parent / "templates"),
    autoescape=True,
    undefined=StrictUndefined,
    keep_trailing_newline=True,
)

RUNS = {
    "passive": "no neural drive",
    "fsa": "FSA (Hilts) design",
    "pso": "FSA + PSO (study cost)",
    "pso_coactivation": "FSA + PSO (co-activation-aware cost)",
}
METRICS = (
    ("cost", "cost (study)", "{:.4f}"),
    ("e_angles", "e_angles", "{:.4f}"),
    ("e_tensions", "e_tensions", "{:.4f}"),
    ("e_rough", "e_rough", "{:.5f}"),
    ("e_coactivation", "e_coactivation", "{:.4f}"),
    ("rms_tracking_error_deg", "RMS tracking error (deg)", "{:.3f}"),
    ("body_gain", "body gain at 1 rad/s", "{:.3f}"),
    ("phase_lag_deg", "phase lag (deg)", "{:.1f}"),
    ("max_abs_ankle_angle_deg", "largest ankle angle (deg)", "{:.2f}"),
    ("peak_tension_cw_N", "peak tension CW (N)", "{:.0f}"),
    ("peak_tension_ccw_N", "peak tension CCW (N)", "{:.0f}"),
    ("coactivation_index", "co-activation index", "{:.3f}"),
)


class ReportError(ValueError):
    """A run directory that lacks what the report needs."""


def _read_json(path: Path) -> dict:
    return read_json(path, ReportError, "run the pipeline step that writes it first")


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise ReportError(f"{path} is missing; run the pipeline step that writes it first")
    with path.open() as handle:
        reader = csv.reader(handle)
        header = next(reader)
        rows = [[float(v) if v not in ("", "nan") else math.nan for v in row] for row in reader]
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def _convergence_figure(histories: dict[str, dict[str, np.ndarray]]):
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for ax, stage in zip(axes, ("tonic", "synapses"), strict=True):
        for label, history in histories.items():
            rows = history["stage_index"] == (0 if stage == "tonic" else 1)
            if rows.any():
                ax.plot(history["epoch"][rows], history["best_cost"][rows], lw=1.4, label=f"best, {label}")
                ax.plot(
                    history["epoch"][rows], history["mean_cost"][rows], lw=0.8, ls=":", label=f"mean, {label}"
                )
        ax.set(xlabel="epoch", ylabel="cost", title=f"stage {stage}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _history(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise ReportError(f"{path} is missing; run the optimization first")
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    stage_index = np.array([0 if r["stage"] == "tonic" else 1 for r in rows])
    return {
        "stage_index": stage_index,
        "epoch": np.array([int(r["epoch"]) for r in rows]),
        "best_cost": np.array([float(r["best_cost"]) for r in rows]),
        "mean_cost": np.array([float(r["mean_cost"]) for r in rows]),
    }


def _fmt(value, pattern="{:.4g}") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return pattern.format(value) if isinstance(value, (int, float)) else str(value)


def _readme_assumptions() -> list[Markup]:
    """The README's list of assumptions and departures (the one owner of that list), one item each, with
    its **bold** kept: from the checkout's README, or from an installed copy's metadata (its description)."""
    root = checkout_root()
    text = (
        (root / "README.md").read_text() if root is not None else metadata("balance-fmu")["Description"] or ""
    )
    match = re.search(r"## Assumptions and departures from the study\n(.*?)(\n## |\Z)", text, re.S)
    if not match:
        return []
    items = re.findall(r"^\d+\. (.*?)(?=^\d+\. |\Z)", match.group(1), re.S | re.M)
    return [Markup(re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", str(escape(" ".join(i.split()))))) for i in items]


def build_report(run_dir: Path, out_dir: Path, results_path: Path) -> dict:
    """Write out_dir/index.html and results_path from the pipeline's run directory."""
    started = time.perf_counter()
    steps = {s.name: folder(run_dir, s.name) for s in STEPS}
    summaries = {n: _read_json(steps[n] / "summary.json") for n in RUNS}
    trajectories = {n: _read_csv(steps[n] / "trajectory.csv") for n in RUNS}
    optimizations = {
        "study cost": _read_json(steps["opt"] / "result.json"),
        "co-activation cost": _read_json(steps["opt_coactivation"] / "result.json"),
    }
    histories = {
        "study cost": _history(steps["opt"] / "history.csv"),
        "co-activation cost": _history(steps["opt_coactivation"] / "history.csv"),
    }
    cmp_pre = _read_json(steps["analysis_pre"] / "comparison.json")
    cmp_post = _read_json(steps["analysis_post"] / "comparison.json")
    try:
        frequency = frequency_report(
            {
                "FSA design": steps["analysis_pre"],
                "FSA + PSO": steps["analysis_post"],
                "study's PSO values": steps["analysis_study"],
                "fitted to people": steps["analysis_fitted"],
            }
        )
    except FileNotFoundError as exc:
        raise ReportError(str(exc)) from exc
    accuracy = _read_json(steps["check"] / "accuracy.json")
    network_svg = steps["network"] / "network.svg"
    diagram = network_svg.read_text() if network_svg.is_file() else None
    if diagram is None:
        raise ReportError(f"{network_svg} is missing; run `python -m pipeline network --diagram`")
    tables = {
        name: _read_csv_rows(steps["opt"] / f"{name}.csv") for name in ("table1_tonic", "table2_synapses")
    }
    # the report's own step is running: its inputs are the others' results
    freshness = {
        s.name: dict(zip(("state", "why"), status(run_dir, s.name), strict=True))
        for s in STEPS
        if s.name != "report"
    }
    profile = optimizations["study cost"]["profile"]
    # the cost as the runs and the optimizations computed it (their experiments' weights and windows)
    run_cost = Cost(**summaries["fsa"]["experiment"]["cost"])
    coactivation_cost = Cost(**optimizations["co-activation cost"]["profile"]["experiment"]["cost"])
    cost_note = (
        f"Cost (study) = {formula(run_cost)}; the co-activation-aware cost = {formula(coactivation_cost)}"
    )
    fig3 = figures.orientation_figure(
        {RUNS[n]: trajectories[n] for n in RUNS}, title="Platform and body orientation (the study's Fig. 3)"
    )
    fig4 = {
        n: figures.tension_figure(trajectories[n], RUNS[n], summaries[n]["coactivation_index"])
        for n in ("pso", "pso_coactivation")
    }

    metric_rows = [
        [label] + [_fmt(summaries[n].get(key), pattern) for n in RUNS] for key, label, pattern in METRICS
    ]
    stage_rows = []
    for label, result in optimizations.items():
        stage_rows.append([label, "seed (FSA)", _fmt(result["seed_cost"]), "", ""])
        for stage, rec in result["stages"].items():
            terms = rec["best_terms"]
            stage_rows.append(
                [
                    label,
                    stage,
                    _fmt(rec["best_cost"]),
                    _fmt(terms.get("rms_tracking_error_deg"), "{:.3f}"),
                    _fmt(terms.get("coactivation_index"), "{:.3f}"),
                ]
            )
    t1 = tables["table1_tonic"]
    table1 = [
        [
            r["neuron"],
            _fmt(float(r["seed"])),
            _fmt(float(r["pso"])),
            _fmt(float(r["diff_percent"]), "{:.1f}"),
            _fmt(float(r["study_hilts"])),
            _fmt(float(r["study_pso"])),
        ]
        for r in t1
    ]
    table2 = []
    for r in tables["table2_synapses"]:
        table2.append(
            [r["group"], r["study_synapses"]]
            + [
                _fmt(float(r[f"{f}_{k}"]), "{:.4g}" if k != "diff_percent" else "{:.1f}")
                for f in ("E_s", "g_max")
                for k in ("seed", "pso", "diff_percent", "study_hilts", "study_pso")
            ]
        )

    versions = summaries["fsa"]["provenance"]["versions"]
    step_times = {
        "baseline simulations (s)": sum(summaries[n].get("wall_time_s", 0.0) for n in ("passive", "fsa")),
        "pre-PSO analysis (s)": cmp_pre.get("wall_time_s"),
        "PSO, study cost (s)": optimizations["study cost"].get("wall_time_s"),
        "PSO, co-activation cost (s)": optimizations["co-activation cost"].get("wall_time_s"),
        "optimized simulations (s)": sum(
            summaries[n].get("wall_time_s", 0.0) for n in ("pso", "pso_coactivation")
        ),
        "post-PSO analysis (s)": cmp_post.get("wall_time_s"),
    }
    fmu_input = summaries["fsa"]["provenance"]["inputs"]["fmu"]
    accuracy_rows = [
        [
            _fmt(r["tolerance"], "{:g}"),
            _fmt(r["max_error_relative_to_peak"]["body_angle"], "{:.1e}"),
            _fmt(max(r["max_error_relative_to_peak"].values()), "{:.1e}"),
        ]
        for r in accuracy["results"]
    ]

    page = TEMPLATES.get_template(
        "report.html"
    ).render(
        profile=profile,
        experiment=profile["base_experiment"],
        pso_seed=optimizations["study cost"]["seed"],
        generated=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        commit=str(summaries["fsa"]["provenance"].get("git_commit")),
        mass_kg=summaries["fsa"]["plant_constants"]["mass_kg"],
        metrics={"header": ["metric", *RUNS.values()], "rows": metric_rows},
        cost_note=cost_note,
        replication=report_replication.context(run_dir),
        subject=report_subject.context(
            steps["fit_human"],
            {option: steps[name] for option, name in ABLATION_STEPS.items()},
            steps["sinusoid_fitted"],
            report_replication.reading_values(run_dir),
        ),
        animation=report_animation.context(run_dir, Path(fmu_input["path"])),
        optimizers=report_optimizers.context(run_dir),
        fig3=figure_uri(fig3),
        fig4=[(RUNS[n], figure_uri(fig)) for n, fig in fig4.items()],
        table1=table1,
        table2=table2,
        stages=stage_rows,
        convergence=figure_uri(_convergence_figure(histories)),
        frequency={
            "figures": [(title, png_file_uri(path)) for title, path in frequency.figures],
            "findings": frequency.findings,
            "tables": frequency.tables,
        },
        diagram=Markup(_strip_xml_header(diagram)),  # our own drawing (pipeline.sns.diagram)
        assumptions=_readme_assumptions(),
        provenance=[
            ["FMU", fmu_input["path"]],
            ["FMU sha256", fmu_input["sha256"][:16] + "…"],
            ["FMU GUID", summaries["fsa"]["fmu_guid"]],
            *[[k, str(v)] for k, v in versions.items()],
        ],
        freshness=[[k, v["state"], v["why"]] for k, v in freshness.items()],
        step_times=[[k, _fmt(v, "{:.1f}")] for k, v in step_times.items()],
        accuracy=accuracy_rows,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "index.html", page)

    results = {
        "profile": profile["name"],
        "runs": {n: {k: summaries[n].get(k) for k, _, _ in METRICS} for n in RUNS},
        "optimization": {
            label: {
                "seed_cost": r["seed_cost"],
                "stages": {
                    s: {
                        "start_cost": v["start_cost"],
                        "best_cost": v["best_cost"],
                        "best_terms": v["best_terms"],
                    }
                    for s, v in r["stages"].items()
                },
                "wall_time_s": r.get("wall_time_s"),
            }
            for label, r in optimizations.items()
        },
        "replication": report_replication.results(run_dir),
        "human_fit": report_subject.results(
            steps["fit_human"],
            {option: steps[name] for option, name in ABLATION_STEPS.items()},
            steps["sinusoid_fitted"],
        ),
        "optimizers": report_optimizers.results(run_dir),
        "frequency_response": frequency.results,
        "wall_times_s": step_times | {"report (s)": time.perf_counter() - started},
        "provenance": {
            "steps": freshness,
            "fmu": fmu_input,
            "versions": versions,
            "pso_seed": optimizations["study cost"]["seed"],
        },
    }
    write_json(results_path, results)
    return results


def _read_csv_rows(path: Path) -> list[dict]:
    if not path.is_file():
        raise ReportError(f"{path} is missing; run the optimization first")
    with path.open() as handle:
        return list(csv.DictReader(handle))


def _strip_xml_header(svg: str) -> str:
    return re.sub(r"^<\?xml[^>]*>\s*(<!DOCTYPE[^>]*>\s*)?", "", svg.strip())
