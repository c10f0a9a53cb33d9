"""The pipeline's report: one self-contained HTML page and results.json with the headline numbers.

It reads what the pipeline's steps wrote into a run directory (nothing is recomputed here except the
figures, which are drawn from the recorded data):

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

import base64
import csv
import html
import io
import json
import math
import re
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.cosim.runfiles import write_json  # noqa: E402
from pipeline.files import atomic_write_text  # noqa: E402

from . import report_animation, report_optimizers, report_replication  # noqa: E402
from .report_frequency import FrequencyReport, frequency_report  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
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
    if not path.is_file():
        raise ReportError(f"{path} is missing; run the pipeline step that writes it first")
    return json.loads(path.read_text())


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise ReportError(f"{path} is missing; run the pipeline step that writes it first")
    with path.open() as handle:
        reader = csv.reader(handle)
        header = next(reader)
        rows = [[float(v) if v not in ("", "nan") else math.nan for v in row] for row in reader]
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def _png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def _orientation_figure(trajectories: dict[str, dict]):
    fig, ax = plt.subplots(figsize=(10, 4.2), layout="constrained")
    first = next(iter(trajectories.values()))
    ax.plot(first["time_s"], first["platform_angle_deg"], color="0.2", lw=1.6, ls="--", label="(1) platform")
    for k, (name, run) in enumerate(trajectories.items(), start=2):
        ax.plot(run["time_s"], run["body_angle_deg"], lw=1.0, label=f"({k}) body: {RUNS[name]}")
    ax.set(
        xlabel="time (s)",
        ylabel="orientation (deg, + = forward lean)",
        title="Platform and body orientation (the study's Fig. 3)",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right", ncol=2)
    return fig


def _tension_figure(trajectories: dict[str, dict], summaries: dict[str, dict]):
    names = [n for n in ("pso", "pso_coactivation") if n in trajectories]
    fig, axes = plt.subplots(
        len(names), 1, figsize=(10, 3.0 * len(names)), layout="constrained", squeeze=False
    )
    for ax, name in zip(axes[:, 0], names, strict=True):
        run = trajectories[name]
        ax.plot(run["time_s"], run["tension_cw_N"], lw=1.0, label="CW muscle (posterior)")
        ax.plot(run["time_s"], run["tension_ccw_N"], lw=1.0, label="CCW muscle (anterior)")
        ci = summaries[name]["coactivation_index"]
        ax.set(ylabel="tension (N)", title=f"{RUNS[name]}: co-activation index {ci:.2f}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    return fig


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


def _table(header: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table class='{cls}'><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(value, pattern="{:.4g}") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return pattern.format(value) if isinstance(value, (int, float)) else html.escape(str(value))


def _readme_assumptions() -> str:
    """The README's list of assumptions and departures (the one owner of that list), as HTML."""
    text = (REPO / "README.md").read_text()
    match = re.search(r"## Assumptions and departures from the study\n(.*?)(\n## |\Z)", text, re.S)
    if not match:
        return "<p>(README.md has no assumptions section)</p>"
    items = re.findall(r"^\d+\. (.*?)(?=^\d+\. |\Z)", match.group(1), re.S | re.M)
    rendered = []
    for item in items:
        item = html.escape(" ".join(item.split()))
        item = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", item)
        rendered.append(f"<li>{item}</li>")
    return "<ol>" + "".join(rendered) + "</ol>"


def _png_file(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()


def _frequency_html(report: FrequencyReport) -> str:
    """The frequency analysis's figures, tables and findings (analysis.report_frequency) as HTML."""
    parts = [
        f"<h3>{html.escape(title)}</h3><img alt='{html.escape(title)}' src='{_png_file(path)}'>"
        for title, path in report.figures
    ]
    parts.append(
        "<h3>Findings</h3><ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in report.findings) + "</ul>"
    )
    for t in report.tables:
        parts.append(f"<h3>{html.escape(t.title)}</h3>")
        parts.append(_table(t.header, [[html.escape(str(c)) for c in row] for row in t.rows]))
        if t.note:
            parts.append(f"<p class='note'>{html.escape(t.note)}</p>")
    return "\n".join(parts)


STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.7em;margin-bottom:.2em}h2{margin-top:1.8em;border-bottom:1px solid #ddd;padding-bottom:.2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.92em}th,td{border:1px solid #ccc;padding:.25em .6em;
text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}
img{max-width:100%}.note{color:#555;font-size:.92em}.svg{max-width:100%;overflow-x:auto}
code{background:#f4f4f4;padding:0 .2em}.pass{color:#176b2c}.fail{color:#b00020}
"""


def build_report(run_dir: Path, out_dir: Path, results_path: Path) -> dict:
    """Write out_dir/index.html and results_path from the pipeline's run directory."""
    started = time.perf_counter()
    summaries = {n: _read_json(run_dir / "runs" / n / "summary.json") for n in RUNS}
    trajectories = {n: _read_csv(run_dir / "runs" / n / "trajectory.csv") for n in RUNS}
    optimizations = {
        "study cost": _read_json(run_dir / "opt" / "result.json"),
        "co-activation cost": _read_json(run_dir / "opt_coactivation" / "result.json"),
    }
    histories = {
        "study cost": _history(run_dir / "opt" / "history.csv"),
        "co-activation cost": _history(run_dir / "opt_coactivation" / "history.csv"),
    }
    cmp_pre = _read_json(run_dir / "analysis_pre" / "comparison.json")
    cmp_post = _read_json(run_dir / "analysis_post" / "comparison.json")
    try:
        frequency = frequency_report(
            {
                "FSA design": run_dir / "analysis_pre",
                "FSA + PSO": run_dir / "analysis_post",
                "study's PSO values": run_dir / "analysis_study",
            }
        )
    except FileNotFoundError as exc:
        raise ReportError(str(exc)) from exc
    accuracy = _read_json(run_dir / "check" / "accuracy.json")
    diagram = (run_dir / "network.svg").read_text() if (run_dir / "network.svg").is_file() else None
    if diagram is None:
        raise ReportError(f"{run_dir / 'network.svg'} is missing; run `python -m pipeline network --diagram`")
    tables = {
        name: _read_csv_rows(run_dir / "opt" / f"{name}.csv") for name in ("table1_tonic", "table2_synapses")
    }
    profile = optimizations["study cost"]["profile"]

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

    page = f"""<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">
<title>Balance control through FMI: McNeal &amp; Hunt rebuilt ({html.escape(profile["name"])} profile)</title>
<style>{STYLE}</style></head><body>
<h1>Balance control through FMI: McNeal &amp; Hunt rebuilt</h1>
<p class="note">Profile <code>{html.escape(profile["name"])}</code> · PSO seed {
        optimizations["study cost"]["seed"]
    } ·
{profile["pso"]["n_particles"]} particles × {profile["pso"]["n_epochs"]} epochs per stage ·
trials of {profile["base_experiment"]["duration_s"]:g} s (platform {
        profile["base_experiment"]["platform"]["amplitude_deg"]:g}° at
{profile["base_experiment"]["platform"]["angular_frequency_rad_s"]:g} rad/s) · generated
{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())} · commit {
        html.escape(str(summaries["fsa"]["provenance"].get("git_commit")))
    }</p>
<p>A 60 kg block person stands on a platform rotating about the ankle axis, driven by two linear-Hill ankle
muscles. The plant is a Modelica model exported as an FMI 2.0 FMU; a synthetic nervous system of
non-spiking neurons (the study's PD + torque-feedback network, designed with the Functional Subnetwork
Approach) closes the loop through fmpy; a two-stage particle swarm tunes it. Every trajectory below was
re-simulated through the FMU by the Python master at the simulation steps
({profile["base_experiment"]["simulation"]["communication_step_ms"]:g} ms communication,
{profile["base_experiment"]["simulation"]["sns_step_ms"]:g} ms SNS).</p>

<h2>Headline numbers</h2>
{_table(["metric", *RUNS.values()], metric_rows)}
<p class="note">Cost = e_angles + e_tensions + e_rough over π ≤ t &lt; end (eqs. 10–13; T is the tension
that statically holds the body, T_max its value at 8°; docs/cosim.md). The co-activation index is
2·Σmin(T_cw, T_ccw)/Σ(T_cw + T_ccw): 0 for reciprocal muscles, 1 for equal pulls.</p>

{report_replication.section(run_dir)}

{report_animation.section(run_dir, Path(summaries["fsa"]["provenance"]["inputs"]["fmu"]["path"]))}

<h2>Fig. 3 — platform and body orientation</h2>
<img alt="orientation" src="{_png(_orientation_figure(trajectories))}">

<h2>Fig. 4 — muscle tensions after PSO</h2>
<img alt="tensions" src="{_png(_tension_figure(trajectories, summaries))}">

<h2>Tables 1–2 — parameters before and after PSO (study cost)</h2>
<h3>Table 1: tonic stimulus currents (nA)</h3>
{_table(["neuron", "seed (Hilts)", "PSO (ours)", "change %", "study: Hilts", "study: PSO"], table1)}
<h3>Table 2: synapse groups</h3>
{
        _table(
            [
                "group",
                "study synapses",
                "E_s seed",
                "E_s PSO",
                "E_s change %",
                "E_s study Hilts",
                "E_s study PSO",
                "g_s seed",
                "g_s PSO",
                "g_s change %",
                "g_s study Hilts",
                "g_s study PSO",
            ],
            table2,
        )
    }
<p class="note">E_s in mV, g_s in µS. Bounds: ±{100 * profile["band"]:.0f} % around each stage's seed.</p>

<h2>PSO convergence</h2>
{_table(["cost", "stage", "best cost", "RMS tracking error (deg)", "co-activation index"], stage_rows)}
<img alt="convergence" src="{_png(_convergence_figure(histories))}">

{report_optimizers.section(run_dir)}

<h2>Frequency response: Peterka's protocol, human data, the SNS as a subject</h2>
<p class="note">PRTS platform tilts through the driven-platform FMU (Peterka's band-averaged FRF with
coherence and 95 % limits), the human reference band (mean ± 2 SD of 49 normal subjects), Pasma et al.
2017's model curves, the linearization about the visited trajectory, and Peterka's independent-channel model
fitted to the SNS (docs/analysis.md, docs/peterka.md).</p>
{_frequency_html(frequency)}

<h2>The network</h2>
<div class="svg">{_strip_xml_header(diagram)}</div>

<h2>Assumptions and departures from the study</h2>
{_readme_assumptions()}

<h2>Provenance</h2>
{
        _table(
            ["item", "value"],
            [
                ["FMU", html.escape(fmu_input["path"])],
                ["FMU sha256", fmu_input["sha256"][:16] + "…"],
                ["FMU GUID", html.escape(summaries["fsa"]["fmu_guid"])],
                *[[html.escape(k), html.escape(str(v))] for k, v in versions.items()],
            ],
        )
    }
<h3>Step durations</h3>
{_table(["step", "wall time"], [[k, _fmt(v, "{:.1f}")] for k, v in step_times.items()])}
<h3>FMU accuracy against its CVODES reference</h3>
{_table(["tolerance", "body angle", "worst output"], accuracy_rows)}
</body></html>
"""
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
        "optimizers": report_optimizers.results(run_dir),
        "frequency_response": frequency.results,
        "wall_times_s": step_times | {"report (s)": time.perf_counter() - started},
        "provenance": {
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
