"""Peterka's protocol as an experiment: PRTS platform tilts through the driven-platform FMU.

The protocol's settings (pipeline.study.protocol.Protocol): conditions, each a PRTS of one length at one
peak-to-peak amplitude, run for a whole number of cycles of which the first is discarded. Conditions of
one PRTS length run in lockstep batches (of at most BATCH_RUNS runs) on the compiled evaluation path
(pipeline.cosim.compiled) through BlockPersonDrivenPlatform.fmu, with the design, the steps and the
controller of the experiment they are given, and one more run with the platform still (quiet stance).
For every condition:

* the body-sway FRF the way Peterka's analysis computes it (analysis.frf.estimate: band-averaged spectra,
  coherence, 95 % limits);
* the linearization about the trajectory the loop visited (analysis.linearize.OrbitLinearization),
  averaged over Peterka's bands like the data, and the bands in which it is to be trusted;
* how far the body went (largest ankle angle against the 8 deg stop, RMS sway).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from analysis.frf.curve import FRFCurve
from analysis.frf.estimate import band_curve, estimate_band_frequency_response
from analysis.linearize import OrbitLinearization
from analysis.stimulus import PRTS
from pipeline.cosim.compiled import CompiledClosedLoop
from pipeline.cosim.master import held_platform
from pipeline.study.experiment import Experiment, shortened
from pipeline.study.protocol import Condition, Protocol

#: the validation criterion of a linear prediction: in bands whose coherence reaches this, agree within
VALIDATION_COHERENCE = 0.9
VALIDATION_GAIN_DB = 2.0
VALIDATION_PHASE_DEG = 15.0


def stimulus_of(condition: Condition) -> PRTS:
    """The condition's PRTS (position in rad)."""
    return PRTS(math.radians(condition.amplitude_deg), condition.states)


@dataclass
class ConditionResult:
    """What one condition produced; ``frf`` and ``linear`` are None when the run failed."""

    condition: Condition
    frf: FRFCurve | None
    linear: FRFCurve | None
    orbit: dict = field(default_factory=dict)
    max_ankle_deg: float = math.nan
    rms_sway_deg: float = math.nan
    failure: str | None = None

    def validation(self) -> dict:
        """Where the linear prediction holds: bands of coherence >= 0.9 within 2 dB and 15 deg."""
        if self.frf is None or self.linear is None:
            return {"checked_bands": 0, "failed_bands": [], "holds": None}
        checked, failed = [], []
        ratios = (self.linear.frd / self.frf.frd).frdata[0, 0]
        for k, f in enumerate(self.frf.freq_hz):
            if not self.frf.coherence[k] >= VALIDATION_COHERENCE:
                continue
            ratio = ratios[k]
            gain_db, phase_deg = 20 * math.log10(abs(ratio)), math.degrees(np.angle(ratio))
            checked.append(float(f))
            if abs(gain_db) > VALIDATION_GAIN_DB or abs(phase_deg) > VALIDATION_PHASE_DEG:
                failed.append(
                    {
                        "freq_hz": float(f),
                        "gain_error_db": gain_db,
                        "phase_error_deg": phase_deg,
                        "coherence": float(self.frf.coherence[k]),
                    }
                )
        return {
            "checked_bands": len(checked),
            "failed_bands": failed,
            "holds": not failed if checked else None,
        }


@dataclass
class ProtocolResult:
    conditions: list[ConditionResult]
    quiet_stance: dict
    wall_time_s: float
    #: of which the co-simulations (compiled path), and the time they simulated (every run of a batch)
    simulation_wall_time_s: float
    simulated_s: float


def _quiet_stance(body_angle_deg: np.ndarray, time_s: np.ndarray, settle_s: float) -> dict:
    """Where the body rests with the platform still: mean lean and range over the settled part."""
    settled = body_angle_deg[time_s >= settle_s]
    return {
        "duration_s": float(time_s[-1]),
        "from_s": settle_s,
        "mean_lean_deg": float(np.mean(settled)),
        "min_deg": float(np.min(settled)),
        "max_deg": float(np.max(settled)),
        "peak_to_peak_deg": float(np.ptp(settled)),
    }


#: runs per lockstep batch: a batch's recordings (plant states and SNS voltages every 10 ms, about 17 MB per
#: run of six 60.5 s cycles) and their linearizations set the command's peak memory; the co-simulation is a
#: small part of the protocol's time (docs/performance.md)
BATCH_RUNS = 1


@dataclass(frozen=True)
class Batch:
    """Runs co-simulated in lockstep: conditions of one PRTS length, for the length's largest number of
    cycles, and optionally the quiet stance (a still platform for as long)."""

    conditions: list[Condition]
    period_s: float
    cycles: int
    quiet_stance: bool

    def experiment(self, experiment: Experiment) -> Experiment:
        """`experiment` for as long as the batch runs."""
        return shortened(experiment, self.cycles * self.period_s)


def _batches(protocol: Protocol) -> list[Batch]:
    """The protocol's batches of at most BATCH_RUNS runs; the quiet stance runs with the first PRTS length."""
    conditions = protocol.conditions()
    batches: list[Batch] = []
    for states in dict.fromkeys(c.states for c in conditions):
        group = [c for c in conditions if c.states == states]
        runs = group if batches else [*group, None]  # None: the quiet stance
        period, cycles = stimulus_of(group[0]).period_s, max(c.cycles for c in group)
        for k in range(0, len(runs), BATCH_RUNS):
            part = runs[k : k + BATCH_RUNS]
            batches.append(Batch([c for c in part if c is not None], period, cycles, None in part))
    return batches


def protocol_duration_s(experiment: Experiment, protocol: Protocol) -> float:
    """Simulated seconds of the protocol's batches, one after the other (what progress counts)."""
    return sum(batch.experiment(experiment).duration_s for batch in _batches(protocol))


def run_protocol(
    driven_fmu, experiment: Experiment, free_parameters, protocol: Protocol, progress=None, executor=None
) -> ProtocolResult:
    """Run every condition of ``protocol`` with ``experiment``'s design, steps and controller; ``progress``,
    if given, is called with the simulated seconds done (of protocol_duration_s).

    The batches run here, one after the other (progress moves within each), or, given an ``executor``
    (pipeline.run.executors: local processes or a Dask cluster), one job per batch on its workers, as many
    at a time as it has slots (progress moves after each group). The batches are independent, so the
    results are the same bit for bit wherever they run."""
    started = time.perf_counter()
    conditions = protocol.conditions()
    batches = _batches(protocol)
    ends = np.cumsum([batch.experiment(experiment).duration_s for batch in batches])
    outcomes = []
    if executor is None:
        for batch, offset in zip(batches, [0.0, *ends[:-1]], strict=True):
            report = None if progress is None else (lambda t, offset=offset: progress(offset + t))
            outcomes.append(_run_batch(driven_fmu, experiment, free_parameters, batch, report))
    else:
        size = executor.slots()
        for start in range(0, len(batches), size):
            group = batches[start : start + size]
            outcomes += executor.map(_run_batch, [(experiment, free_parameters, batch) for batch in group])
            if progress is not None:
                progress(float(ends[start + len(group) - 1]))
    results: dict[Condition, ConditionResult] = {}
    quiet = None
    simulation_s = simulated_s = 0.0
    for found, batch_quiet, timing in outcomes:
        results.update(found)
        quiet = quiet or batch_quiet
        simulation_s, simulated_s = simulation_s + timing[0], simulated_s + timing[1]
    elapsed = time.perf_counter() - started
    return ProtocolResult([results[c] for c in conditions], quiet, elapsed, simulation_s, simulated_s)


def _run_batch(driven_fmu, experiment, free_parameters, batch: Batch, progress=None):
    """One lockstep batch.

    Returns ({condition: result}, the quiet-stance record or None, (simulation wall s, simulated s)).
    """
    group, with_quiet_stance, period = batch.conditions, batch.quiet_stance, batch.period_s
    x = batch.experiment(experiment)
    h_s = x.simulation.communication_step_s
    n_runs = len(group) + int(with_quiet_stance)
    with CompiledClosedLoop(driven_fmu, x, n_runs, record_states=True) as loop:
        stimuli = [stimulus_of(c) for c in group]
        platform = np.zeros((n_runs, loop.n_steps, 2))
        for i, st in enumerate(stimuli):
            platform[i] = held_platform(st.position, st.velocity, loop.n_steps, h_s)
        free = np.tile(np.asarray(free_parameters, dtype=float), (n_runs, 1))
        started = time.perf_counter()
        trajectories = loop.run(free, platform=platform, progress=progress)
        timing = (time.perf_counter() - started, n_runs * x.duration_s)
        out = {}
        t = trajectories.time_s[:-1]  # whole cycles
        for i, (condition, st) in enumerate(zip(group, stimuli, strict=True)):
            failure = trajectories.failures[i]
            if failure is not None:
                out[condition] = ConditionResult(condition, None, None, failure=failure.message)
                continue
            body = np.radians(trajectories.data["body_angle_deg"][i, :-1])
            frf = estimate_band_frequency_response(t, st.position(t), body, st, label=condition.label)
            orbit = OrbitLinearization(loop, trajectories, i, platform[i], period, free[i])
            linear = band_curve(st, orbit.frequency_response, f"{condition.label}_linear")
            analysed = trajectories.time_s >= period
            out[condition] = ConditionResult(
                condition,
                frf,
                linear,
                orbit=orbit.operating_point,
                max_ankle_deg=float(np.max(np.abs(trajectories.data["ankle_angle_deg"][i]))),
                rms_sway_deg=float(np.std(trajectories.data["body_angle_deg"][i, analysed])),
            )
        quiet = None
        if with_quiet_stance:
            i = len(group)
            if trajectories.failures[i] is not None:
                quiet = {"failure": trajectories.failures[i].message}
            else:
                quiet = _quiet_stance(trajectories.data["body_angle_deg"][i], trajectories.time_s, period)
    return out, quiet, timing
