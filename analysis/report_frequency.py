"""The frequency analysis's part of the report: :func:`frequency_report` reads the directories that
:func:`analysis.frequency_step.run_frequency` wrote back as data (tables, figures, findings), rendered by
:mod:`analysis.report`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from analysis.frequency_step import ERROR_COHERENCE
from analysis.icfit import PARAMETERS
from pipeline.run.files import read_json


@dataclass
class ReportTable:
    title: str
    header: list[str]
    rows: list[list]
    note: str = ""


@dataclass
class FrequencyReport:
    """What the report shows of the frequency analysis of several designs."""

    figures: list[tuple[str, Path]] = field(default_factory=list)
    tables: list[ReportTable] = field(default_factory=list)
    findings: list[str] = field(default_factory=list)
    results: dict = field(default_factory=dict)


def _read(path: Path) -> dict:
    return read_json(path, FileNotFoundError, "run `python -m analysis frequency` first")


def frequency_report(designs: dict[str, Path]) -> FrequencyReport:
    """The report's data from the analysis directories of ``designs`` ({label: directory})."""
    report = FrequencyReport()
    for label, directory in designs.items():
        summary = _read(directory / "comparison.json")
        protocol = _read(directory / "protocol.json")
        fits = _read(directory / "icfit.json")
        human = _read(directory / "human_comparison.json")
        for name, title in (
            ("bode_human", "against the human data"),
            ("bode_amplitudes", "amplitude dependence"),
            ("bode_peterka2002", "against Peterka 2002, digitized second-hand (an illustration)"),
        ):
            if (directory / f"{name}.png").is_file():
                report.figures.append((f"{label}: {title}", directory / f"{name}.png"))
        report.tables.append(_fit_table(label, fits))
        report.tables.append(_amplitude_table(label, summary))
        report.tables.append(_human_table(label, human))
        report.tables.append(_error_table(label, summary))
        report.findings += _findings(label, summary, protocol)
        report.results[label] = {
            "errors": summary["errors"],
            "linear_prediction": summary["linear_prediction"],
            "upright": summary["upright"],
            "quiet_stance": summary["quiet_stance"],
            "human_inside": summary["human_inside"],
            "icfit": {
                k: {p: v["parameters"][p]["normalized"] for p in v["parameters"]}
                for k, v in fits["fits"].items()
            },
            "protocol_wall_time_s": summary["protocol_wall_time_s"],
            "peterka2002": summary.get("peterka2002"),
        }
    return report


def _fmt(value, pattern: str = "{:.3g}") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return pattern.format(value)


def _fit_table(label: str, fits: dict) -> ReportTable:
    header = ["parameter", "unit", *fits["fits"], *[f"human: {n}" for n in fits["literature_names"].values()]]
    rows = []
    for p in PARAMETERS:
        row = [p.symbol, p.unit]
        for fit in fits["fits"].values():
            entry = fit["parameters"][p.symbol]
            lo, hi = entry["ci95_normalized"]
            if entry["at_bound"]:
                ci = "at bound"
            elif entry["undetermined"]:
                ci = "undetermined"
            else:
                ci = f"[{_fmt(lo)}, {_fmt(hi)}]"
            row.append(f"{_fmt(entry['normalized'])} {ci}")
        row += [_fmt(values[p.symbol]) for values in fits["literature"].values()]
        rows.append(row)
    rows.append(
        [
            "stable / RMS rel. error",
            "",
            *[f"{f['stable']} / {_fmt(f['rms_relative_error'], '{:.2f}')}" for f in fits["fits"].values()],
            *[""] * len(fits["literature"]),
        ]
    )
    return ReportTable(
        f"{label}: our SNS if it were a subject (IC model fits, 95 % intervals)",
        header,
        rows,
        "K_P, K_D, K_pas, B_pas normalized by m·g·h, K_F multiplied by it; W_P fixed at 1 (the SNS senses the"
        " ankle angle only). Human columns: Pasma et al. 2017's sets, normalized by their subjects' m·g·h. "
        + " ".join(fits["literature_sources"].values()),
    )


def _amplitude_table(label: str, summary: dict) -> ReportTable:
    series = summary["amplitude_dependence"]
    if not series:
        return ReportTable(f"{label}: amplitude dependence", ["condition"], [], "every run failed")
    freqs = series[0]["freq_hz"]
    header = ["condition", "RMS sway (deg)", *[f"{f:.3g} Hz" for f in freqs]]
    rows = []
    for s in series:
        if s["freq_hz"] != freqs:
            continue
        gains = [
            f"{g:.2f}" + ("*" if c < ERROR_COHERENCE else "")
            for g, c in zip(s["gain"], s["coherence"], strict=True)
        ]
        rows.append([s["label"], _fmt(s["rms_sway_deg"], "{:.2f}"), *gains])
    return ReportTable(
        f"{label}: amplitude dependence (sway gain per band)",
        header,
        rows,
        f"* coherence below {ERROR_COHERENCE}",
    )


def _human_table(label: str, human: dict) -> ReportTable:
    rows = []
    for condition, c in human["conditions"].items():
        rows.append(
            [
                condition,
                c["label"],
                *[
                    ("g" if b["gain_inside"] else "·")
                    + ("p" if b["phase_inside"] else "·")
                    + ("*" if b["phase_test_vacuous"] else "")
                    for b in c["bands"]
                ],
                f"{c['both_inside']}/{c['n_bands']}",
                f"{c['both_inside_1sd']}/{c['n_bands']}",
                f"{c['rms_log_gain_db']:.1f} dB, {c['rms_phase_deg']:.0f}°",
            ]
        )
    freqs = next(iter(human["conditions"].values()))["bands"] if human["conditions"] else []
    return ReportTable(
        f"{label}: inside the human band (log gain and circular phase within 2 SD of the mean), band by band "
        "(g: gain, p: phase; *: a phase band that covers the whole circle, which any phase passes)",
        [
            "condition",
            "human",
            *[f"{b['freq_hz']:g} Hz" for b in freqs],
            "both ±2 SD",
            "both ±1 SD",
            "RMS from mean",
        ],
        rows,
        f"Human data: {human['source']}. The log-gain SD is SD/mean of the source's linear statistics. "
        "Their sway is a hip segment and they have vestibular input; ours is"
        " the block body and the controller is proprioceptive only (a vestibular-loss subject's situation).",
    )


def _error_table(label: str, summary: dict) -> ReportTable:
    rows = []
    for condition, refs in summary["errors"].items():
        for ref, e in refs.items():
            rows.append(
                [
                    condition,
                    ref,
                    _fmt(e["rms_gain_error_db"], "{:.2f}"),
                    _fmt(e["rms_phase_error_deg"], "{:.1f}"),
                    e["bands_used"],
                    e["bands_dropped"],
                ]
            )
    return ReportTable(
        f"{label}: RMS differences (gain dB, phase deg) over bands of coherence ≥ {ERROR_COHERENCE}",
        ["condition", "against", "gain (dB)", "phase (deg)", "bands used", "bands dropped"],
        rows,
    )


def _findings(label: str, summary: dict, protocol: dict) -> list[str]:
    out = []
    up, quiet = summary["upright"], summary["quiet_stance"]
    if up.get("linearizable", True) is False:
        text = f"{label}: the loop has no linearization at upright ({up['reason']})"
    elif up.get("exists", True):
        state = "unstable" if not up["closed_loop_stable"] else "stable"
        pole = up["max_real_pole_per_s"]
        text = f"{label}: linearized at upright the loop is {state} (largest real pole {pole:+.2f} /s)"
    else:
        # the linearization's own reason (older results did not record one): no cause is assumed here
        reason = f" ({up['reason']})" if up.get("reason") else ""
        text = f"{label}: the loop has no equilibrium at upright with the platform still{reason}"
    if quiet and "mean_lean_deg" in quiet:
        text += (
            f"; with the platform still the co-simulated body rests at {quiet['mean_lean_deg']:+.2f}° and"
            f" stays within [{quiet['min_deg']:+.2f}°, {quiet['max_deg']:+.2f}°]"
            f" ({quiet['peak_to_peak_deg']:.2f}° p-p)"
        )
    out.append(text + ".")
    beside = summary.get("peterka2002")
    if beside:
        out.append(
            f"{label}, {beside['amplitude_deg']:g}° p-p: {beside['rms_log_gain_db']:.1f} dB and"
            f" {beside['rms_phase_deg']:.0f}° RMS from the digitized Peterka 2002 curve (second-hand, panel"
            " unverified: an illustration, not a test)."
        )
    for c in protocol["conditions"]:
        v = c["linear_prediction"]
        if c["failure"]:
            out.append(f"{label}, {c['label']}: the run failed ({c['failure']}).")
        elif v["holds"] is None:
            out.append(
                f"{label}, {c['label']}: no band reaches coherence 0.9; the linear prediction is not checked."
            )
        elif v["holds"]:
            out.append(
                f"{label}, {c['label']}: the linear prediction holds in all {v['checked_bands']} bands of"
                " coherence ≥ 0.9."
            )
        else:
            misses = ", ".join(
                f"{b['freq_hz']:.3g} Hz ({b['gain_error_db']:+.1f} dB, {b['phase_error_deg']:+.0f}°)"
                for b in v["failed_bands"]
            )
            out.append(
                f"{label}, {c['label']}: the linear prediction misses {len(v['failed_bands'])} of"
                f" {v['checked_bands']} bands of coherence ≥ 0.9: {misses}."
            )
    return out
