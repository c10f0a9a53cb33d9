"""The `frequency` analysis (Peterka's protocol) and its part of the report.

:func:`run_frequency` runs the protocol of a profile (or the default one) on a design, fits the
independent-channel model to every condition, compares the 80-state responses with the human data, and
writes, into one directory:

    frf.csv                 per condition and band: gain, phase, coherence, 95 % limits, the linear
                            prediction and the IC fit
    protocol.json           the conditions, how far the body went, where the linear prediction holds,
                            quiet stance, the protocol's wall time
    icfit.json              "our SNS if it were a subject": the fitted parameters with confidence intervals
    human_comparison.json   band by band: log-gain and phase z-scores, inside ±2 SD and ±1 SD or not
    peterka.json            the literature models (Pasma 2017 Tables 1 and 3) as drawn
    linearization.json      the upright linearization: a stability finding
    comparison.json         the summary (RMS errors over bands of coherence >= 0.8, amplitude dependence)
    bode_human.{png,svg}, bode_amplitudes.{png,svg}

:func:`frequency_report` reads such directories back as data (tables, figures, findings) for the report.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np

from analysis.bode import Envelope, bode_figure, save_figure
from analysis.frf.compare import rms_log_gain_error_db, rms_phase_error_deg
from analysis.frf.curve import FRFCurve
from analysis.frf.margins import loop_margins
from analysis.human import SOURCE, compare_with_human, load_human_frfs, matching_condition
from analysis.icfit import PARAMETERS, fit_independent_channel, normalized_parameters
from analysis.linearize import NoOperatingPoint, linearize
from analysis.peterka import (
    closed_loop_frequency_response,
)
from analysis.peterka_literature import (
    LITERATURE_SETS,
    scaled_peterka_model,
)
from analysis.peterka_parameters import (
    BodyParameters,
    PeterkaModel,
)
from analysis.protocol import ConditionResult, protocol_duration_s, run_protocol, stimulus_of
from fmu.freshness import DEFAULT_DRIVEN_FMU, require_current_fmu
from pipeline.cosim.master import ClosedLoop, PlantConstants
from pipeline.cosim.runfiles import write_json
from pipeline.run.files import atomic_write_text, read_json
from pipeline.run.progress import Progress
from pipeline.run.provenance import record
from pipeline.run.rundir import OutputFolder, check_output_path
from pipeline.study.balance import STUDY_HILTS, STUDY_PSO
from pipeline.study.experiment import load_experiment, with_reading
from pipeline.study.params import load_params
from pipeline.study.protocol import HUMAN_PRTS_STATES, Protocol

#: the study's own parameter values by column (Tables 1-2)
STUDY_VALUES = {"hilts": STUDY_HILTS, "pso": STUDY_PSO}
#: the driven-platform plant the protocol needs, beside the study's plant
#: RMS error tables use only bands whose coherence reaches this
ERROR_COHERENCE = 0.8
DENSE_HZ = np.geomspace(0.01, 3.0, 200)
#: the literature models are drawn as published (scaled to the body by m g h); the JNER set was fitted
#: with acceleration feedback, which the model lacks, and is unstable with its activation dynamics without
#: it: it is drawn without them
AS_PUBLISHED = {"pasma2017": {"include_activation": True}, "pasma2017jner": {"include_activation": False}}


def body_parameters(constants: PlantConstants) -> BodyParameters:
    """Peterka's body from the FMU's own numbers."""
    return BodyParameters(
        mass_kg=constants.mass_kg,
        com_height_m=constants.com_height_m,
        inertia_kg_m2=constants.inertia_kg_m2,
        gravity_m_s2=constants.gravity_m_s2,
    )


def literature_models(body: BodyParameters) -> dict[str, PeterkaModel]:
    """Pasma 2017's two sets with their published sensory weights, scaled to ``body``."""
    return {
        key: scaled_peterka_model(
            body, key, proprioceptive_weight=s.controller.proprioceptive_weight, **AS_PUBLISHED[key]
        )
        for key, s in LITERATURE_SETS.items()
    }


def _model_label(key: str, model: PeterkaModel) -> str:
    activation = "with" if model.activation is not None else "without"
    w_p = model.controller.proprioceptive_weight
    return f"{LITERATURE_SETS[key].short_name} (W_P {w_p:g}, {activation} activation)"


def upright_stability(loop: ClosedLoop, free) -> dict:
    """The loop linearized at upright: poles, margins, operating point (a stability finding). A design
    with no upright equilibrium (a latched muscle) gets exists = False and the reason."""
    try:
        lin = linearize(loop, free)
    except NoOperatingPoint as exc:
        return {"exists": False, "reason": str(exc), "closed_loop_stable": None, "max_real_pole_per_s": None}
    poles = lin.poles()
    margins = loop_margins(lin.loop_transfer)
    return {
        "exists": True,
        "operating_point": lin.operating_point,
        "closed_loop_poles": [[float(p.real), float(p.imag)] for p in poles],
        "closed_loop_stable": bool(np.all(poles.real < 0)),
        "max_real_pole_per_s": float(np.max(poles.real)),
        "loop_margins": margins,
    }


def _errors(curve: FRFCurve, reference: FRFCurve) -> dict:
    """RMS gain (dB) and phase (deg) errors over the bands of coherence >= 0.8, and how many were dropped."""
    keep = curve.coherence >= ERROR_COHERENCE
    entry = {"bands_used": int(np.count_nonzero(keep)), "bands_dropped": int(np.count_nonzero(~keep))}
    if not keep.any():
        return entry | {"rms_gain_error_db": None, "rms_phase_error_deg": None}
    part, ref = curve.select(keep), reference.select(keep)
    return entry | {
        "rms_gain_error_db": rms_log_gain_error_db(part, ref),
        "rms_phase_error_deg": rms_phase_error_deg(part, ref),
    }


def _human_curve(human) -> FRFCurve:
    return FRFCurve.from_arrays(
        human.key, human.freq_hz, human.gain_mean * np.exp(1j * np.radians(human.phase_mean_deg))
    )


def run_frequency(
    fmu_path: Path,
    experiment_name: str,
    params_path: Path | None,
    out: Path,
    profile: str | None = None,
    amplitudes_deg=None,
    cycles: int | None = None,
    study_values: str | None = None,
    reading: str | None = None,
    force: bool = False,
    subject: Path | None = None,
) -> dict:
    """Peterka's protocol on a design: FRFs, IC fits, human comparison, linearizations; write the files
    into the folder `out` (new, empty, or replaced with `force`: pipeline.run.rundir).

    The parameters: a file (``params_path``), the study's own values (``study_values``: "hilts" or "pso",
    Tables 1-2), or the design's defaults; ``reading`` replaces the experiment's reading. ``subject``: a
    folder of ``python -m analysis fit-human``, whose fitted network unknowns and free parameters are run
    (its out-of-sample checks).
    """
    started = time.perf_counter()
    check_output_path(out)
    require_current_fmu(fmu_path)
    if profile is not None:
        from pipeline.study.profile import load_profile

        loaded = load_profile(profile, reading=reading)
        experiment, protocol = loaded.base_experiment, loaded.protocol
    else:
        experiment, protocol = load_experiment(experiment_name), Protocol()
        if reading is not None:
            experiment = with_reading(experiment, reading)
    if subject is not None:
        from pipeline.replication.evaluate import with_values

        fitted = json.loads((Path(subject) / "fit.json").read_text())
        if fitted["reading"] != experiment.reading:
            raise ValueError(
                f"--subject {subject} was fitted under the reading {fitted['reading']!r}, this analysis runs "
                f"{experiment.reading!r}"
            )
        experiment = with_values(experiment, fitted["network_unknowns"])
        params_path = Path(subject) / "best_params.json"
    changes = {"amplitudes_deg": tuple(amplitudes_deg or ()), "cycles": cycles}
    protocol = protocol.replace(**{k: v for k, v in changes.items() if v})
    with OutputFolder(out, "frequency", force=force) as folder:
        return _run(fmu_path, experiment, params_path, folder.path, protocol, study_values, started)


def _run(fmu_path, experiment, params_path, out: Path, protocol, study_values, started: float) -> dict:
    with ClosedLoop(fmu_path, experiment, 1) as loop:
        if not loop.driven:
            raise ValueError(
                f"{fmu_path} moves its own platform; Peterka's protocol needs the driven-platform plant"
                f" ({DEFAULT_DRIVEN_FMU.name})"
            )
        spec = loop.network.spec
        if study_values is not None:
            table = STUDY_VALUES[study_values]
            free = np.array([table[n] for n in spec.free_parameter_names()])
        elif params_path is not None:
            free = load_params(params_path, spec)
        else:
            free = spec.free_parameter_defaults()
        upright = upright_stability(loop, free)
        body = body_parameters(loop.plant_constants)
        constants = dataclasses.asdict(loop.plant_constants)
    with Progress("frequency protocol", protocol_duration_s(experiment, protocol), "s") as progress:
        result = run_protocol(fmu_path, experiment, free, protocol, progress=progress.update)
    models = literature_models(body)
    human = load_human_frfs()
    fits, comparisons, errors = {}, {}, {}
    for c in result.conditions:
        if c.frf is None:
            continue
        label = c.condition.label
        fits[label] = fit_independent_channel(c.frf, stimulus_of(c.condition), body)
        errors[label] = {
            key: _errors(c.frf, FRFCurve.from_frd(key, closed_loop_frequency_response(m, c.frf.freq_hz)))
            for key, m in models.items()
        } | {"linear_prediction": _errors(c.frf, c.linear)}
        match = matching_condition(human, c.condition.amplitude_deg)
        if c.condition.states == HUMAN_PRTS_STATES and match is not None:
            comparisons[label] = compare_with_human(c.frf, match)
            errors[label]["human_mean"] = _errors(c.frf, _human_curve(match))
    _write_frf_csv(out / "frf.csv", result.conditions, fits)
    write_json(
        out / "icfit.json",
        {
            "fits": {label: fit.to_record() for label, fit in fits.items()},
            "literature": {
                key: normalized_parameters(
                    LITERATURE_SETS[key].controller, LITERATURE_SETS[key].subject.gravitational_stiffness
                )
                for key in LITERATURE_SETS
            },
            "literature_sources": {key: s.citation + " " + s.table for key, s in LITERATURE_SETS.items()},
            "literature_names": {key: s.short_name for key, s in LITERATURE_SETS.items()},
        },
    )
    write_json(out / "human_comparison.json", {"source": SOURCE, "conditions": comparisons})
    write_json(
        out / "peterka.json",
        {key: m.to_record() | {"label": _model_label(key, m)} for key, m in models.items()},
    )
    write_json(out / "linearization.json", upright)
    figures = _figures(result.conditions, models, human, fits)
    for name, fig in figures.items():
        save_figure(fig, out / name)
    protocol_record = {
        "protocol": dataclasses.asdict(protocol),
        "conditions": [_condition_record(c) for c in result.conditions],
        "quiet_stance": result.quiet_stance,
        "protocol_wall_time_s": result.wall_time_s,
        "simulation_wall_time_s": result.simulation_wall_time_s,
        "simulated_s": result.simulated_s,
    }
    write_json(out / "protocol.json", protocol_record)
    summary = {
        "protocol": protocol_record["protocol"],
        "errors": errors,
        "amplitude_dependence": _amplitude_dependence(result.conditions),
        "linear_prediction": {c.condition.label: c.validation() for c in result.conditions},
        "upright": {
            k: upright[k]
            for k in ("exists", "reason", "closed_loop_stable", "max_real_pole_per_s")
            if k in upright
        },
        "quiet_stance": result.quiet_stance,
        "human_inside": {
            k: {
                n: v[n]
                for n in (
                    "gain_inside",
                    "phase_inside",
                    "both_inside",
                    "both_inside_1sd",
                    "vacuous_phase_bands_hz",
                    "rms_log_gain_db",
                    "rms_phase_deg",
                    "n_bands",
                )
            }
            for k, v in comparisons.items()
        },
        "plant_constants": constants,
        "parameters": dict(zip(spec.free_parameter_names(), map(float, free), strict=True)),
        "parameter_source": f"the study's {study_values} values"
        if study_values
        else str(params_path or "defaults"),
        "reading": experiment.reading,
        "protocol_wall_time_s": result.wall_time_s,
        "provenance": record({"fmu": Path(fmu_path), **({"params": params_path} if params_path else {})}),
    }
    summary["wall_time_s"] = time.perf_counter() - started
    write_json(out / "comparison.json", summary)
    return summary


def _condition_record(c: ConditionResult) -> dict:
    return {
        "label": c.condition.label,
        "states": c.condition.states,
        "amplitude_deg": c.condition.amplitude_deg,
        "cycles": c.condition.cycles,
        "failure": c.failure,
        "max_ankle_deg": c.max_ankle_deg,
        "rms_sway_deg": c.rms_sway_deg,
        "linear_prediction": c.validation(),
        "orbit": c.orbit,
    }


def _amplitude_dependence(conditions: list[ConditionResult]) -> list[dict]:
    """Per condition: the sway gain at every band (and its coherence), for the amplitude series."""
    return [
        {
            "label": c.condition.label,
            "states": c.condition.states,
            "amplitude_deg": c.condition.amplitude_deg,
            "freq_hz": c.frf.freq_hz.tolist(),
            "gain": c.frf.gain.tolist(),
            "coherence": c.frf.coherence.tolist(),
            "rms_sway_deg": c.rms_sway_deg,
        }
        for c in conditions
        if c.frf is not None
    ]


FRF_COLUMNS = (
    "condition",
    "states",
    "amplitude_deg",
    "freq_hz",
    "gain",
    "phase_deg",
    "coherence",
    "confidence_radius",
    "linear_gain",
    "linear_phase_deg",
    "icfit_gain",
    "icfit_phase_deg",
)


def _write_frf_csv(path: Path, conditions: list[ConditionResult], fits: dict) -> None:
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(FRF_COLUMNS)
    for c in conditions:
        if c.frf is None:
            continue
        fit = fits[c.condition.label].curve
        fit_at = dict(zip(fit.freq_hz.tolist(), fit.response, strict=True))
        for k, f in enumerate(c.frf.freq_hz):
            h_fit = fit_at.get(float(f))
            writer.writerow(
                [
                    c.condition.label,
                    c.condition.states,
                    repr(c.condition.amplitude_deg),
                    repr(float(f)),
                    repr(float(c.frf.gain[k])),
                    repr(float(np.degrees(np.angle(c.frf.response[k])))),
                    repr(float(c.frf.coherence[k])),
                    repr(float(c.frf.confidence_radius[k])),
                    repr(float(c.linear.gain[k])),
                    repr(float(np.degrees(np.angle(c.linear.response[k])))),
                    "" if h_fit is None else repr(float(abs(h_fit))),
                    "" if h_fit is None else repr(float(np.degrees(np.angle(h_fit)))),
                ]
            )
    atomic_write_text(path, buffer.getvalue())


def _figures(conditions, models, human, fits) -> dict:
    """bode_human: the 80-state conditions inside the human bands; bode_amplitudes: the amplitude series."""
    dense = {
        key: FRFCurve.from_frd(key, closed_loop_frequency_response(m, DENSE_HZ)) for key, m in models.items()
    }
    names = {key: _model_label(key, m) for key, m in models.items()}
    model_styles = {
        key: {"label": names[key], "linewidth": 1.5, "color": color}
        for key, color in zip(dense, ("0.2", "0.55"), strict=False)
    }
    reference = next(iter(dense))
    figures = {}
    human_runs = [
        c
        for c in conditions
        if c.frf is not None
        and c.condition.states == HUMAN_PRTS_STATES
        and matching_condition(human, c.condition.amplitude_deg) is not None
    ]
    if human_runs:
        envelopes = []
        curves = [*dense.values()]
        styles = dict(model_styles)
        # each human band in a tint of the colour of the SNS response at its amplitude
        palette = (("tab:blue", "#c6dbef"), ("tab:red", "#fcbba1"), ("tab:green", "#c7e9c0"))
        human_runs.sort(key=lambda c: c.condition.amplitude_deg)
        for (color, tint), c in zip(palette, human_runs, strict=False):
            h = matching_condition(human, c.condition.amplitude_deg)
            a = c.condition.amplitude_deg
            envelopes.append(Envelope(h.label, h.freq_hz, h.gain_band, h.phase_band_deg, color=tint))
            curves += [c.frf, c.linear]
            styles[c.frf.label] = {"label": f"SNS, {a:g} deg p-p (95 % limits)", "color": color}
            styles[c.linear.label] = {
                "label": f"linear prediction, {a:g} deg",
                "color": color,
                "linestyle": "--",
                "marker": "x",
            }
        figures["bode_human"] = bode_figure(
            curves,
            title="Body sway / platform tilt, 80-state PRTS, against 49 normal subjects",
            phase_reference=reference,
            envelopes=envelopes,
            styles=styles,
        )
    series = [c for c in conditions if c.frf is not None and c.condition.states != HUMAN_PRTS_STATES]
    series = sorted(
        series or [c for c in conditions if c.frf is not None], key=lambda c: c.condition.amplitude_deg
    )
    if series:
        curves = [dense[reference]]
        styles = {reference: model_styles[reference]}
        colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, len(series)))
        for color, c in zip(colors, series, strict=True):
            a = c.condition.amplitude_deg
            curves += [c.frf, c.linear]
            styles[c.frf.label] = {"label": f"SNS {a:g} deg p-p", "color": color}
            styles[c.linear.label] = {
                "label": f"linear {a:g} deg",
                "linestyle": ":",
                "linewidth": 1.2,
                "color": color,
            }
        figures["bode_amplitudes"] = bode_figure(
            curves,
            title=f"Amplitude dependence, {series[0].condition.states}-state PRTS",
            phase_reference=reference,
            styles=styles,
        )
    return figures


# ---------------------------------------------------------------------------------------------------------
# The report's part: data, figures and findings (rendered by analysis.report)
# ---------------------------------------------------------------------------------------------------------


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
    if up.get("exists", True):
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
