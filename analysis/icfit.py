"""The SNS as a subject: Peterka's independent-channel model fitted to a measured FRF.

The way Peterka fits subjects: least squares on the complex FRF over the bands up to about 2 Hz, weighted
by coherence, with the bounds of his published fitting code (K_P in [1, 4] m g h, K_D in [0.1, 2] m g h s,
tau_d in [0.02, 0.35] s; FRF_fit_and_plot_Reimann, hendrikreimann/CoBaL, via the shared/data README). The
model here (analysis.peterka) also has passive stiffness and damping and a low-pass torque feedback
K_F / (tau_F s + 1), whose bounds are ours (PARAMETERS). The sensory weight is fixed at W_P = 1: the SNS
senses the ankle angle only.

* Residuals: ``sqrt(coherence) * (H_model - H) / |H|`` (real and imaginary parts), so that every band
  counts by its relative error and noisy bands count less. The model is averaged over each band's
  harmonics the way the estimator averages the data (analysis.frf.estimate.band_curve), a refinement of
  evaluating it at the band's mean frequency.
* Starts: the two Pasma 2017 sets scaled to the body, then seeded random points inside the bounds; the
  best stable solution wins (an unstable parameter set's FRF describes no steady state).
* Confidence intervals: the linearized covariance ``s^2 (J^T J)^-1`` of the normalized parameters at the
  solution (those not at a bound; the others held there), ``s^2`` the residual variance, times Student's t
  at 97.5 % with ``2 bands - free parameters`` degrees of freedom. They are local and assume independent
  residuals; a parameter at a bound has none, and one the data do not determine an unbounded one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.optimize
import scipy.stats

from analysis.frf.curve import FRFCurve
from analysis.frf.estimate import band_curve
from analysis.peterka import ExactResponse, closed_loop_response, closed_loop_system
from analysis.peterka_literature import LITERATURE_SETS, scaled_peterka_model
from analysis.peterka_parameters import BodyParameters, ControllerParameters, PeterkaModel
from analysis.stimulus import PRTS


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter: its ControllerParameters field, symbol, normalization and bounds."""

    field: str
    symbol: str
    #: the power of m g h it is divided by to be normalized (1: gains, -1: K_F, 0: times)
    mgh_power: int
    unit: str
    bounds: tuple[float, float]  # normalized
    source: str


PARAMETERS = (
    FitParameter("kp_nm_per_rad", "K_P", 1, "m g h", (1.0, 4.0), "Peterka's fitting code"),
    FitParameter("kd_nms_per_rad", "K_D", 1, "m g h s", (0.1, 2.0), "Peterka's fitting code"),
    FitParameter("delay_s", "tau_d", 0, "s", (0.02, 0.35), "Peterka's fitting code"),
    FitParameter("kt_rad_per_nm", "K_F", -1, "1/(m g h)", (0.0, 5.0), "ours: 4.5 x Pasma 2017's 1.1"),
    FitParameter("tt_s", "tau_F", 0, "s", (1.0, 100.0), "ours: around Pasma 2017's 17.4 s"),
    FitParameter("kpas_nm_per_rad", "K_pas", 1, "m g h", (0.0, 1.0), "ours: passive < m g h"),
    FitParameter("bpas_nms_per_rad", "B_pas", 1, "m g h s", (0.0, 1.0), "ours"),
)
#: bands above this are not fitted (Peterka: "generally not above about 2 Hz"; the 80-state PRTS's last
#: band is at 2.2 Hz, the 242-state PRTS's at 2.36 Hz)
MAX_FIT_FREQ_HZ = 2.25
RANDOM_STARTS = 2
#: relative tolerance on the cost and on the parameters: far below the data's confidence limits
FIT_TOLERANCE = 1e-7
#: model evaluations per start (a start that has not converged by then is reported by its status)
MAX_EVALUATIONS = 1500
CONFIDENCE = 0.95


@dataclass
class ICFit:
    """A fitted independent-channel model and how well it is determined."""

    model: PeterkaModel
    normalized: dict[str, float]
    confidence_intervals: dict[str, tuple[float, float]]  # normalized; NaN where undefined
    at_bound: dict[str, bool]
    rms_relative_error: float
    bands_fitted: int
    stable: bool
    curve: FRFCurve  # the fitted model on the data's bands
    starts: list[dict] = field(default_factory=list)

    def to_record(self) -> dict:
        mgh = self.model.body.gravitational_stiffness
        rows = {}
        for p in PARAMETERS:
            lo, hi = self.confidence_intervals[p.symbol]
            rows[p.symbol] = {
                "value": getattr(self.model.controller, p.field),
                "normalized": self.normalized[p.symbol],
                "normalized_unit": p.unit,
                "ci95_normalized": [lo, hi],
                "at_bound": self.at_bound[p.symbol],
                "undetermined": math.isinf(lo),
                "bounds_normalized": list(p.bounds),
                "bounds_source": p.source,
            }
        return {
            "parameters": rows,
            "proprioceptive_weight": self.model.controller.proprioceptive_weight,
            "mgh_nm_per_rad": mgh,
            "rms_relative_error": self.rms_relative_error,
            "bands_fitted": self.bands_fitted,
            "stable": self.stable,
            "starts": self.starts,
        }


def normalized_parameters(controller: ControllerParameters, mgh: float) -> dict[str, float]:
    """The fitted parameters of ``controller`` in the normalized units of :data:`PARAMETERS`."""
    return {p.symbol: getattr(controller, p.field) / mgh**p.mgh_power for p in PARAMETERS}


def _model(body: BodyParameters, x: np.ndarray) -> PeterkaModel:
    mgh = body.gravitational_stiffness
    values = {p.field: float(v) * mgh**p.mgh_power for p, v in zip(PARAMETERS, x, strict=True)}
    return PeterkaModel(body, ControllerParameters(**values, proprioceptive_weight=1.0))


def _stable(model: PeterkaModel) -> bool:
    return bool(np.max(control.poles(closed_loop_system(model)).real) < 0)


def _confidence_intervals(result, at_bound: dict[str, bool]) -> dict[str, tuple[float, float]]:
    """Linearized 95 % intervals of the parameters not at a bound, the others held at their bound.

    From the SVD of the residuals' Jacobian J = U S V^T over those parameters: var_i = s^2 sum_k
    V_ik^2 / S_k^2. A parameter with a share in a direction the data do not determine (S_k below 1e-10
    of the largest) gets an unbounded interval, not the finite one a pseudo-inverse would make up.
    """
    intervals = {p.symbol: (math.nan, math.nan) for p in PARAMETERS}
    free = [k for k, p in enumerate(PARAMETERS) if not at_bound[p.symbol]]
    dof = result.fun.size - len(free)
    if not free or dof <= 0:
        return intervals
    variance = 2.0 * result.cost / dof
    _, singular, vt = np.linalg.svd(result.jac[:, free], full_matrices=False)
    determined = singular > 1e-10 * singular[0]
    spread = np.sum((vt[determined].T / singular[determined]) ** 2, axis=1)
    undetermined = (
        np.any(np.abs(vt[~determined]) > 1e-8, axis=0) if not determined.all() else np.zeros(len(free), bool)
    )
    half = scipy.stats.t.ppf(0.5 + CONFIDENCE / 2, dof) * np.sqrt(variance * spread)
    for k, h, unbounded in zip(free, half, undetermined, strict=True):
        v = result.x[k]
        intervals[PARAMETERS[k].symbol] = (-math.inf, math.inf) if unbounded else (float(v - h), float(v + h))
    return intervals


def fit_independent_channel(
    frf: FRFCurve, stimulus: PRTS, body: BodyParameters, *, random_starts: int = RANDOM_STARTS, seed: int = 0
) -> ICFit:
    """Fit Peterka's IC model (W_P = 1) to a body-sway FRF estimated with Peterka's bands.

    Parameters
    ----------
    frf : FRFCurve
        From :func:`analysis.frf.estimate.estimate_band_frequency_response` on ``stimulus`` (with coherence).
    stimulus : PRTS
        The stimulus that produced it (fixes the bands' harmonics for the model's band average).
    body : BodyParameters
        The subject's body (m, h, J, g): here the plant's.
    """
    if frf.coherence is None:
        raise ValueError(f"curve {frf.label!r} has no coherence; fit an estimated FRF")
    use = (frf.freq_hz <= MAX_FIT_FREQ_HZ) & np.isfinite(frf.coherence)
    if np.count_nonzero(use) * 2 <= len(PARAMETERS):
        raise ValueError(
            f"{np.count_nonzero(use)} bands up to {MAX_FIT_FREQ_HZ} Hz leave too few residuals for"
            f" {len(PARAMETERS)} parameters"
        )
    data = frf.response[use]
    weight = np.sqrt(frf.coherence[use]) / np.abs(data)
    lower = np.array([p.bounds[0] for p in PARAMETERS])
    upper = np.array([p.bounds[1] for p in PARAMETERS])
    exact = {}

    def curve(x) -> np.ndarray:
        model = _model(body, x)

        def response(f):
            if "diagram" not in exact:  # the fixed part of the diagram, wired once per fit
                exact["diagram"] = ExactResponse(model, f)
            return closed_loop_response(exact["diagram"](model))

        return band_curve(stimulus, response, "fit", output="body_angle").response[use]

    def residuals(x) -> np.ndarray:
        e = weight * (curve(x) - data)
        return np.concatenate([e.real, e.imag])

    mgh = body.gravitational_stiffness
    starts = []
    for source in LITERATURE_SETS:
        scaled = normalized_parameters(scaled_peterka_model(body, source).controller, mgh)
        starts.append((f"{source} (scaled)", np.clip([scaled[p.symbol] for p in PARAMETERS], lower, upper)))
    rng = np.random.default_rng(seed)
    starts += [(f"random {k + 1}", rng.uniform(lower, upper)) for k in range(random_starts)]
    best, records = None, []
    for name, x0 in starts:
        result = scipy.optimize.least_squares(
            residuals,
            x0,
            bounds=(lower, upper),
            x_scale="jac",
            ftol=FIT_TOLERANCE,
            xtol=FIT_TOLERANCE,
            max_nfev=MAX_EVALUATIONS,
        )
        stable = _stable(_model(body, result.x))
        records.append(
            {"start": name, "cost": float(result.cost), "stable": stable, "status": int(result.status)}
        )
        key = (not stable, result.cost)
        if best is None or key < best[0]:
            best = (key, result, stable)
    _, result, stable = best
    model = _model(body, result.x)
    at_bound = {
        p.symbol: bool(
            np.isclose(v, lo, rtol=0, atol=1e-6 * (hi - lo))
            or np.isclose(v, hi, rtol=0, atol=1e-6 * (hi - lo))
        )
        for p, v, lo, hi in zip(PARAMETERS, result.x, lower, upper, strict=True)
    }
    intervals = _confidence_intervals(result, at_bound)
    fitted = curve(result.x)
    rms = float(np.sqrt(np.mean(np.abs((fitted - data) / data) ** 2)))
    return ICFit(
        model=model,
        normalized=normalized_parameters(model.controller, mgh),
        confidence_intervals=intervals,
        at_bound=at_bound,
        rms_relative_error=rms,
        bands_fitted=int(np.count_nonzero(use)),
        stable=stable,
        curve=FRFCurve(f"{frf.label}_icfit", control.frd(fitted, frf.omega[use]), method="icfit"),
        starts=records,
    )
