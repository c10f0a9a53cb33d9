"""The replication scorecard: each of the study's claims, the metric that judges it, a fixed threshold.

The thresholds were fixed before any reading was searched, and are never tuned to pass; the "erratic"
threshold was stated before the measure was computed on any run (docs/replication.md). A claim about a
controller is judged on its run through the FMU at the experiment's own (simulation) steps, over the cost
window, except the passive claim, judged on the last 10 s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from pipeline.replication.metrics import periodic_shares, rests_on_stop, tension_floor
from pipeline.study.balance import GAIN_NEURONS
from pipeline.study.cost import window_mask

#: passive: "slumped to one side and remained stationary": on a stop (|ankle| >= 7 deg) and still
STOP_MIN_DEG = 7.0
STILL_RANGE_DEG = 0.5
STILL_WINDOW_S = 10.0
#: FSA values "erratic": tracking error at least twice the study-PSO values', and an erratic body: at least
#: this share of the body angle's power away from every harmonic of the platform frequency (what does not
#: repeat from cycle to cycle; a periodic distortion, such as clipping at the tension cap, is reported as
#: "overcompensating", not counted as erratic)
ERRATIC_TRACKING_RATIO = 2.0
ERRATIC_SHARE = 0.05
#: study-PSO values "track well ... phase lag ... similar to human balance control"
TRACKING_RMS_MAX_DEG = 0.5
LAG_RANGE_DEG = (5.0, 40.0)
#: "minimum muscle activation only fell to about 20 % of the peak": each muscle's floor in 10-35 %
FLOOR_RANGE = (0.10, 0.35)

#: The controllers the scorecard runs, with what they are.
CONTROLLERS = {
    "passive": "no neural drive (Fig. 3, line 2)",
    "study_hilts": "the study's start values, Tables 1-2 'Hilts' columns (line 3)",
    "study_pso": "the study's PSO values, Tables 1-2 'PSO' columns (line 4, Fig. 4)",
    "our_pso": "our two-stage PSO from the Hilts seed",
}


@dataclass(frozen=True)
class Claim:
    """One row of the scorecard: a claim of the study and how it is judged."""

    id: str
    subject: str
    quote: str
    metric: str
    value: str
    passed: bool
    numbers: dict

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RunEvidence:
    """What the scorecard reads of one run: its sampled columns and its cost."""

    columns: dict[str, np.ndarray]
    cost: float
    rms_tracking_error_deg: float
    phase_lag_deg: float
    e_rough: float = math.nan

    def window(self, start_s: float, end_s: float) -> dict[str, np.ndarray]:
        t = self.columns["time_s"]
        keep = window_mask(t, start_s, end_s)
        return {k: v[keep] for k, v in self.columns.items()}


@dataclass(frozen=True)
class PsoEvidence:
    """Our PSO from the Hilts seed: the tonic currents before and after, and the result's cost (at the
    scorecard's steps)."""

    seed_tonic: dict[str, float]
    best_tonic: dict[str, float]
    cost: float
    label: str = "our PSO"


def fmt(x: float, digits: int = 3) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.{digits}g}"


def score_claims(
    runs: dict[str, RunEvidence],
    window: tuple[float, float],
    omega: float,
    our_pso: PsoEvidence | None,
) -> list[Claim]:
    """The scorecard rows. `runs` holds passive, study_hilts and study_pso; `our_pso` may be None (that row
    then fails, saying no PSO result was given)."""
    claims = []
    passive = runs["passive"].columns
    smallest, moved = rests_on_stop(passive["ankle_angle_deg"], passive["time_s"], STILL_WINDOW_S)
    claims.append(
        Claim(
            "passive_slumps",
            "passive",
            "the body slumped to one side and remained stationary for the duration of the run "
            "(Fig. 3, line 2)",
            f"rests on a stop: |ankle| >= {STOP_MIN_DEG:g} deg and moves < {STILL_RANGE_DEG:g} deg over the "
            f"last {STILL_WINDOW_S:g} s",
            f"min |ankle| {smallest:.2f} deg, range {moved:.3f} deg",
            smallest >= STOP_MIN_DEG and moved < STILL_RANGE_DEG,
            {"min_abs_ankle_deg": smallest, "ankle_range_deg": moved},
        )
    )
    hilts, study = runs["study_hilts"], runs["study_pso"]
    body = hilts.window(*window)
    shares = periodic_shares(body["time_s"], body["body_angle_deg"], omega)
    ratio = hilts.rms_tracking_error_deg / study.rms_tracking_error_deg
    claims.append(
        Claim(
            "fsa_erratic",
            "study_hilts",
            "the muscles actuated, but the behavior is erratic and the muscles are overcompensating (line 3)",
            f"tracking error >= {ERRATIC_TRACKING_RATIO:g}x the study-PSO values', and non-harmonic share of "
            f"body-angle power (away from every harmonic of the platform frequency) >= {ERRATIC_SHARE:g}; "
            "the harmonic share (overcompensating, clipped) is reported",
            f"RMS {fmt(hilts.rms_tracking_error_deg)} deg = {fmt(ratio)}x; non-harmonic share "
            f"{fmt(shares['non_harmonic'])} (cycle-to-cycle variability {fmt(shares['cycle_variability'])}); "
            f"harmonic share {fmt(shares['harmonic'])}",
            ratio >= ERRATIC_TRACKING_RATIO and shares["non_harmonic"] >= ERRATIC_SHARE,
            {
                "rms_tracking_error_deg": hilts.rms_tracking_error_deg,
                "tracking_ratio": ratio,
                "non_harmonic_share": shares["non_harmonic"],
                "harmonic_share": shares["harmonic"],
                "fundamental_share": shares["fundamental"],
                "cycle_variability": shares["cycle_variability"],
            },
        )
    )
    claims.append(tracking_claim(study))
    claims.append(coactivation_claim(study, window))
    claims.append(_direction_claim(our_pso, study.cost))
    return claims


def tracking_claim(run: RunEvidence, subject: str = "study_pso") -> Claim:
    """Row 3 on a run of the study's sinusoid: its RMS tracking error and phase lag."""
    lag = run.phase_lag_deg
    return Claim(
        "pso_tracks",
        subject,
        "the body tracks well with the platform ... the phase lag appears to show a delay similar to that "
        "seen in human balance control (line 4)",
        f"RMS tracking error <= {TRACKING_RMS_MAX_DEG:g} deg; lag {LAG_RANGE_DEG[0]:g}-{LAG_RANGE_DEG[1]:g} "
        "deg at the platform frequency (Peterka's model: about 16 deg)",
        f"RMS {fmt(run.rms_tracking_error_deg)} deg, lag {fmt(lag)} deg",
        run.rms_tracking_error_deg <= TRACKING_RMS_MAX_DEG and LAG_RANGE_DEG[0] <= lag <= LAG_RANGE_DEG[1],
        {"rms_tracking_error_deg": run.rms_tracking_error_deg, "phase_lag_deg": lag},
    )


def coactivation_claim(run: RunEvidence, window: tuple[float, float], subject: str = "study_pso") -> Claim:
    """Row 4 on a run of the study's sinusoid: each muscle's tension floor over the cost window."""
    tensions = run.window(*window)
    floors = {m: tension_floor(tensions[f"tension_{m}_N"]) for m in ("cw", "ccw")}
    return Claim(
        "pso_coactivates",
        subject,
        "keeping both muscles actuated throughout ... minimum muscle activation only fell to about 20 % of "
        "the peak (Fig. 4, Discussion)",
        f"each muscle's minimum tension over the cost window is {FLOOR_RANGE[0]:.0%}-{FLOOR_RANGE[1]:.0%} of "
        "its peak",
        f"CW {fmt(100 * floors['cw'])} %, CCW {fmt(100 * floors['ccw'])} %",
        all(FLOOR_RANGE[0] <= f <= FLOOR_RANGE[1] for f in floors.values()),
        {f"floor_{m}": f for m, f in floors.items()},
    )


def _direction_claim(our_pso: PsoEvidence | None, study_cost: float) -> Claim:
    quote = (
        "the tonic stimuli decreased overall, with a 2/3 reduction to Kd and about an order of magnitude for "
        "the Kp and Kt inputs (Table 1)"
    )
    metric = "all three tonic currents decrease, and the cost is no worse than the study-PSO values' cost"
    if our_pso is None:
        return Claim("pso_direction", "our_pso", quote, metric, "no PSO result given", False, {})
    change = {
        g: our_pso.best_tonic[f"{g}.I_tonic"] / our_pso.seed_tonic[f"{g}.I_tonic"] for g in GAIN_NEURONS
    }
    described = ", ".join(f"{g} x{fmt(r)}" for g, r in change.items())
    return Claim(
        "pso_direction",
        "our_pso",
        quote,
        metric,
        f"{our_pso.label}: {described}; cost {fmt(our_pso.cost, 4)} vs {fmt(study_cost, 4)}",
        all(r < 1.0 for r in change.values()) and our_pso.cost <= study_cost,
        {"tonic_ratio": change, "cost": our_pso.cost, "study_pso_cost": study_cost},
    )


def markdown(claims: list[Claim]) -> str:
    """The scorecard as a Markdown table."""
    lines = ["| claim (study) | metric | ours | result |", "|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.quote} | {c.metric} | {c.value} | {'pass' if c.passed else 'FAIL'} |")
    return "\n".join(lines) + "\n"
