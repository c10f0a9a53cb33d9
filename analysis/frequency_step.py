"""The `frequency` analysis (Peterka's protocol), the pipeline step ``python -m analysis frequency``.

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

:func:`analysis.report_frequency.frequency_report` reads such directories back for the report.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import time
from contextlib import nullcontext
from pathlib import Path

import matplotlib
import numpy as np

from analysis.bode import Envelope, bode_figure, save_figure
from analysis.frf.compare import rms_log_gain_error_db, rms_phase_error_deg
from analysis.frf.curve import FRFCurve
from analysis.frf.margins import loop_margins
from analysis.human import (
    SOURCE,
    compare_with_digitized,
    compare_with_human,
    digitized_curve,
    load_human_frfs,
    load_peterka2002_curve,
    matching_condition,
)
from analysis.icfit import fit_independent_channel, normalized_parameters
from analysis.linearize import NoOperatingPoint, NotLinearizable, linearize
from analysis.peterka import closed_loop_frequency_response
from analysis.peterka_literature import LITERATURE_SETS, scaled_peterka_model
from analysis.peterka_parameters import BodyParameters, PeterkaModel
from analysis.protocol import ConditionResult, protocol_duration_s, run_protocol, stimulus_of
from fmu.freshness import DEFAULT_DRIVEN_FMU, require_current_fmu
from pipeline.cosim.master import ClosedLoop, PlantConstants
from pipeline.cosim.runfiles import write_json
from pipeline.run.executors import InProcess, check_executor_options, opened_executor
from pipeline.run.files import atomic_write_text
from pipeline.run.progress import Progress
from pipeline.run.provenance import record
from pipeline.run.rundir import OutputFolder, check_output_path
from pipeline.study.balance import STUDY_HILTS, STUDY_PSO
from pipeline.study.experiment import load_experiment, with_reading
from pipeline.study.params import load_params
from pipeline.study.protocol import HUMAN_PRTS_STATES, PETERKA_PRTS_STATES, Protocol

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
    with no upright equilibrium (a latched muscle) gets exists = False and the reason; one whose upright
    point has no half-cycle linearization gets linearizable = False and the reason."""
    try:
        lin = linearize(loop, free)
    except NoOperatingPoint as exc:
        return {"exists": False, "reason": str(exc), "closed_loop_stable": None, "max_real_pole_per_s": None}
    except NotLinearizable as exc:
        return {
            "exists": True,
            "linearizable": False,
            "reason": str(exc),
            "closed_loop_stable": None,
            "max_real_pole_per_s": None,
        }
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
    workers: int | None = None,
    cluster: str | None = None,
) -> dict:
    """Peterka's protocol on a design: FRFs, IC fits, human comparison, linearizations; write the files
    into the folder `out` (new, empty, or replaced with `force`: pipeline.run.rundir).

    The parameters: a file (``params_path``), the study's own values (``study_values``: "hilts" or "pso",
    Tables 1-2), or the design's defaults; ``reading`` replaces the experiment's reading. ``subject``: a
    folder of ``python -m analysis fit-human``, whose fitted design values and free parameters are run
    (its out-of-sample checks).

    The protocol's batches run in this process, one after the other (by default), on `workers` local
    processes, or on the Dask `cluster` ("local" or a scheduler address; pipeline.run.executors), one job
    per batch; the results are the same wherever they run, and the summary's provenance says where.
    """
    started = time.perf_counter()
    check_output_path(out)
    check_executor_options(workers, cluster)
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
        from analysis.subject import load_subject

        experiment, params_path = load_subject(Path(subject), experiment)
    changes = {"amplitudes_deg": tuple(amplitudes_deg or ()), "cycles": cycles}
    protocol = protocol.replace(**{k: v for k, v in changes.items() if v})
    # this process unless other workers are asked for: there its progress moves within each batch
    here = cluster is None and (workers or 1) == 1
    with (
        OutputFolder(out, "frequency", force=force) as folder,
        nullcontext() if here else opened_executor(fmu_path, workers, cluster) as executor,
    ):
        return _run(fmu_path, experiment, params_path, folder.path, protocol, study_values, started, executor)


def _run(
    fmu_path, experiment, params_path, out: Path, protocol, study_values, started: float, executor
) -> dict:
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
    evaluation = (executor or InProcess(fmu_path)).describe()
    with Progress("frequency protocol", protocol_duration_s(experiment, protocol), "s") as progress:
        result = run_protocol(
            fmu_path, experiment, free, protocol, progress=progress.update, executor=executor
        )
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
    peterka2002 = _peterka2002_run(result.conditions)
    beside_peterka2002 = None
    if peterka2002 is not None:
        beside_peterka2002 = compare_with_digitized(peterka2002.frf, load_peterka2002_curve())
        write_json(out / "peterka2002.json", beside_peterka2002)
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
    if peterka2002 is not None:
        figures["bode_peterka2002"] = _peterka2002_figure(peterka2002, models)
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
            for k in ("exists", "linearizable", "reason", "closed_loop_stable", "max_real_pole_per_s")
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
        "peterka2002": None
        if beside_peterka2002 is None
        else {k: beside_peterka2002[k] for k in ("rms_log_gain_db", "rms_phase_deg", "amplitude_deg")},
        "plant_constants": constants,
        "parameters": dict(zip(spec.free_parameter_names(), map(float, free), strict=True)),
        "parameter_source": f"the study's {study_values} values"
        if study_values
        else str(params_path or "defaults"),
        "reading": experiment.reading,
        "protocol_wall_time_s": result.wall_time_s,
        "provenance": record(
            {"fmu": Path(fmu_path), **({"params": params_path} if params_path else {})},
            evaluation=evaluation,
        ),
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


def _peterka2002_run(conditions: list[ConditionResult]) -> ConditionResult | None:
    """The run to set beside the digitized Peterka 2002 curve: the 242-state PRTS at its 2 deg p-p."""
    amplitude = load_peterka2002_curve().amplitude_deg
    for c in conditions:
        if (
            c.frf is not None
            and c.condition.states == PETERKA_PRTS_STATES
            and math.isclose(c.condition.amplitude_deg, amplitude)
        ):
            return c
    return None


def _peterka2002_figure(run: ConditionResult, models) -> matplotlib.figure.Figure:
    """Our 2 deg p-p response beside the digitized Peterka 2002 curve (second-hand: illustration only)."""
    digitized = digitized_curve("peterka2002_digitized", load_peterka2002_curve())
    key = next(iter(models))
    lo = min(run.frf.freq_hz[0], digitized.freq_hz[0]) * 0.9
    hi = max(run.frf.freq_hz[-1], digitized.freq_hz[-1]) * 1.1
    model = FRFCurve.from_frd(key, closed_loop_frequency_response(models[key], np.geomspace(lo, hi, 200)))
    styles = {
        key: {"label": _model_label(key, models[key]), "color": "0.4", "linewidth": 1.2},
        run.frf.label: {"label": f"SNS, {run.condition.amplitude_deg:g} deg p-p, 242-state PRTS"},
        digitized.label: {
            "label": "Peterka 2002 Fig. 5C, digitized second-hand (unverified; phase interpolated)",
            "color": "k",
            "marker": "s",
            "markersize": 4,
            "linestyle": "none",
        },
    }
    return bode_figure(
        [model, run.frf, digitized],
        title="Against Peterka 2002 (2 deg p-p, eyes closed): an illustration, not a test",
        phase_reference=key,
        styles=styles,
        show_coherence=False,
    )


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
