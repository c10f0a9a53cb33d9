"""The SNS as a human subject: run the way people's sway responses were taken, and scored against them.

A subject (the network's free parameters and design values) is run through the human reference data's
conditions (analysis/data/README.md): the 80-state PRTS, eyes closed (the SNS has no vision), at the data's
amplitudes (0.5 and 1 deg p-p), through the driven-platform plant on the compiled path, with one more run on
a still platform for its tonic tension. Its FRF is Peterka's estimate (analysis.frf.estimate). Its cost is

    mean over conditions and bands of  c * (z_gain^2 + z_phase^2) + (1 - c) * 2 * Z_INCOHERENT^2
    + sum over muscles of  max(0, tonic tension % of F_max - TONIC_LIMIT_PERCENT)^2 / TONIC_SCALE^2
    + ON_STOP_COST * the mean share of time the ankle rests on its stop

with z the band's log-gain and circular-phase z-scores against the group (analysis.human.z_scores: the
human SD is the unit) and c its coherence: a band whose response does not follow the tilt counts as far
outside, so an erratic subject is not rewarded for its noise. The fit to people (analysis.humanfit)
minimizes it; a fitted subject is loaded from the fit's folder here, and analysis.subject_sinusoid runs it on
the study's own task, out of sample.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from analysis.frf.estimate import estimate_band_frequency_response
from analysis.human import compare_with_human, load_human_frfs, matching_condition
from analysis.protocol import stimulus_of
from pipeline.cosim.compiled import CompiledClosedLoop
from pipeline.cosim.master import held_platform
from pipeline.sns.model import SpecError
from pipeline.study.balance import build_balance_network
from pipeline.study.experiment import Experiment, shortened
from pipeline.study.protocol import HUMAN_AMPLITUDES_DEG, HUMAN_PRTS_STATES, Condition

#: the z of a band whose coherence is 0: four SD from people, in gain and in phase
Z_INCOHERENT = 4.0
#: tonic tension allowed in quiet stance, % of F_max per muscle, and the excess that costs as much as one
#: band 1 SD off. No stored source gives people's quiet-stance activation in % of maximal force; 10 % is a
#: project choice, low enough that the controller cannot stand by co-contraction (docs/analysis.md)
TONIC_LIMIT_PERCENT = 10.0
TONIC_SCALE = 2.0
#: the cost of a subject that rests on the ankle stop for a whole run: as much again as following nothing
#: (every band incoherent). A subject that leans on the stop moves with the platform (gain 1, phase 0 at low
#: frequencies), closer to people's low-frequency response than one that sways and falls: without this term
#: the fit prefers a fallen subject (measured: the first structured fit ended on the stop, cost 20.6)
ON_STOP_COST = 2.0 * Z_INCOHERENT**2
#: an ankle within this of its stop's limit counts as resting on it: the stop's softplus already carries a
#: leaning body there (one without angle feedback rests at 7.9 deg of the 8 deg limit), and a subject that
#: sways as people do under a 1 deg p-p tilt comes nowhere near
ON_STOP_MARGIN_DEG = 1.0


def fit_conditions(cycles: int) -> list[Condition]:
    """The human data's conditions: 80-state PRTS at each of its amplitudes."""
    return [Condition(HUMAN_PRTS_STATES, a, cycles) for a in HUMAN_AMPLITUDES_DEG]


def subject_of(experiment: Experiment, design_values: dict[str, float]) -> Experiment:
    """The experiment with a candidate's design values in its [design] section."""
    return dataclasses.replace(experiment, design={**experiment.design, **design_values})


def band_cost(comparison: dict) -> float:
    """Mean over the bands of c (z_gain^2 + z_phase^2) + (1 - c) 2 Z_INCOHERENT^2."""
    terms = []
    for b in comparison["bands"]:
        c = (
            0.0
            if b["coherence"] is None or not math.isfinite(b["coherence"])
            else min(max(b["coherence"], 0.0), 1.0)
        )
        terms.append(c * (b["gain_z"] ** 2 + b["phase_z"] ** 2) + (1.0 - c) * 2.0 * Z_INCOHERENT**2)
    return float(np.mean(terms))


def tonic_penalty(tonic_percent: dict[str, float]) -> float:
    return float(sum(max(0.0, p - TONIC_LIMIT_PERCENT) ** 2 for p in tonic_percent.values()) / TONIC_SCALE**2)


def on_stop_penalty(on_stop_fraction: dict[str, float]) -> float:
    """ON_STOP_COST times the mean over the runs of the share of time the ankle rests on its stop."""
    return ON_STOP_COST * float(np.mean(list(on_stop_fraction.values())))


def run_subject(driven_fmu, experiment: Experiment, free: np.ndarray, cycles: int) -> dict:
    """One subject (the experiment's design, these free parameters in the network's order) through the
    human conditions and a still platform: each condition's comparison with people, the quiet-stance tonic
    tension, the time on the ankle stop, the cost; or the cost inf and the failure if a run failed."""
    return run_subjects(driven_fmu, experiment, [({}, free)], cycles)[0]


def run_subjects(
    driven_fmu,
    experiment: Experiment,
    subjects: Sequence[tuple[Mapping[str, float], np.ndarray]],
    cycles: int,
) -> list[dict]:
    """run_subject for several subjects, each (design values over the experiment's [design], free
    parameters), their runs side by side as lanes of one closed loop per wiring: each subject's record is
    bit for bit the one it gets alone (tests/analysis/test_humanfit.py), in less time (the network's step is
    vectorized over the lanes). A subject whose design the network refuses gets the cost inf and the
    reason."""
    conditions = fit_conditions(cycles)
    x = shortened(experiment, cycles * stimulus_of(conditions[0]).period_s)
    records: list[dict | None] = [None] * len(subjects)
    # a value at the end of its range can drop a subnetwork (a reweighting ratio of 1 needs none), and
    # lanes share their wiring: one loop per wiring
    wirings: dict[tuple, list[int]] = {}
    for k, (values, _) in enumerate(subjects):
        try:
            spec = build_balance_network(subject_of(x, values).balance_design())
        except (SpecError, ValueError) as exc:
            records[k] = {"cost": math.inf, "failure": f"the network refuses this design: {exc}"}
            continue
        wiring = (tuple(n.name for n in spec.neurons), tuple((s.name, s.pre, s.post) for s in spec.synapses))
        wirings.setdefault(wiring, []).append(k)
    for group in wirings.values():
        group_records = _run_lanes(driven_fmu, x, [subjects[k] for k in group], conditions)
        for k, record in zip(group, group_records, strict=True):
            records[k] = record
    return records


def _run_lanes(driven_fmu, x: Experiment, subjects, conditions: list[Condition]) -> list[dict]:
    """run_subjects for subjects of one wiring, in one closed loop."""
    stimuli = [stimulus_of(c) for c in conditions]
    period = stimuli[0].period_s
    n_runs = len(conditions) + 1  # and the still platform's
    designs = [values for values, _ in subjects for _ in range(n_runs)]
    # the loop's own design is the first subject's: the others must share its wiring
    with CompiledClosedLoop(driven_fmu, subject_of(x, designs[0]), len(designs), designs=designs) as loop:
        platform = np.zeros((len(designs), loop.n_steps, 2))
        for i, st in enumerate(stimuli):
            platform[i::n_runs] = held_platform(
                st.position, st.velocity, loop.n_steps, x.simulation.communication_step_s
            )
        free = np.array([free for _, free in subjects for _ in range(n_runs)])
        trajectories = loop.run(free, platform=platform)
        f_max = loop.plant_constants.max_tension_N  # F_max, the muscles' cap (not the cost's T_max)
        on_stop_deg = math.degrees(loop.plant_constants.joint_limit_rad) - ON_STOP_MARGIN_DEG
    human = load_human_frfs()
    t = trajectories.time_s[:-1]
    settled = trajectories.time_s >= period
    runs = [c.label for c in conditions] + ["quiet_stance"]
    records = []
    for j in range(len(subjects)):
        own = slice(j * n_runs, (j + 1) * n_runs)
        failed = [f.message for f in trajectories.failures[own] if f is not None]
        if failed:
            records.append({"cost": math.inf, "failure": failed[0]})
            continue
        data = {name: column[own] for name, column in trajectories.data.items()}
        comparisons = {}
        for i, (condition, st) in enumerate(zip(conditions, stimuli, strict=True)):
            body = np.radians(data["body_angle_deg"][i, :-1])
            frf = estimate_band_frequency_response(t, st.position(t), body, st, label=condition.label)
            comparisons[condition.label] = compare_with_human(
                frf, matching_condition(human, condition.amplitude_deg)
            )
        quiet = len(conditions)
        tonic = {
            m: 100.0 * float(np.mean(data[f"tension_{m}_N"][quiet, settled])) / f_max for m in ("cw", "ccw")
        }
        on_stop = {
            run: float(np.mean(np.abs(data["ankle_angle_deg"][i]) >= on_stop_deg))
            for i, run in enumerate(runs)
        }
        cost = float(np.mean([band_cost(c) for c in comparisons.values()]))
        cost += tonic_penalty(tonic) + on_stop_penalty(on_stop)
        records.append(
            {
                "cost": cost,
                "comparisons": comparisons,
                "quiet_tonic_percent_fmax": tonic,
                "on_stop_fraction": on_stop,
            }
        )
    return records


def load_subject(fit_dir: Path, experiment: Experiment) -> tuple[Experiment, Path]:
    """A fitted subject (a folder of fit-human) on `experiment`: the experiment with its fitted design
    values, and its free-parameter file. Refuses a subject fitted under another reading."""
    from pipeline.run.files import read_json

    fitted = read_json(fit_dir / "fit.json", ValueError, "run python -m analysis fit-human first")
    if fitted["reading"] != experiment.reading:
        raise ValueError(
            f"--subject {fit_dir} was fitted under the reading {fitted['reading']!r}, this analysis runs "
            f"{experiment.reading!r}"
        )
    return subject_of(experiment, fitted["design_values"]), fit_dir / "best_params.json"
