"""Stability margins: :func:`loop_margins`, the gain/phase/stability margins of a loop transfer, with its
open-loop right-half-plane poles and the closed loop's stability."""

from __future__ import annotations

import control
import numpy as np
from scipy import optimize


def loop_margins(loop: control.LTI) -> dict:
    """Stability margins of a SISO loop transfer ``L`` (closed loop ``L / (1 + L)``), JSON-serializable.

    Always: the number of open-loop poles in the right half plane, whether ``feedback(L, 1)`` is stable
    and its largest real pole part. Margins say how far a stable closed loop is from instability, so they
    are given only for a stable one (``"available": True``): every gain crossover and phase crossover
    (a loop that is unstable for lower gains shows a gain margin below 1, i.e. negative in dB), and the
    stability margin (minimum distance of the Nyquist curve to -1). Otherwise ``"available": False`` and
    ``"reason"`` says why. Frequencies in Hz, phases in degrees.

    The crossovers are found on the state-space frequency response (a dense log grid, then Brent's
    method): ``control.stability_margins`` works on transfer-function polynomials, whose coefficients
    overflow for loops of tens of states such as the SNS closed loop.
    """
    if not isinstance(loop, (control.StateSpace, control.TransferFunction)) or not loop.issiso():
        raise ValueError(f"loop must be a SISO StateSpace or TransferFunction, got {loop!r:.80}")
    if not loop.isctime():
        raise ValueError("loop must be a continuous-time system")
    ol = control.poles(loop)
    cl = control.poles(control.feedback(loop, 1))
    result = {
        "open_loop_rhp_poles": int(np.sum(ol.real > 0)),
        "closed_loop_stable": bool(np.all(cl.real < 0)),
        "closed_loop_max_real_pole": float(np.max(cl.real)),
    }
    if not result["closed_loop_stable"]:
        return result | {
            "available": False,
            "reason": (
                f"the loop is unstable at the operating point (closed-loop pole with real part "
                f"{result['closed_loop_max_real_pole']:+.3g} /s): gain and phase margins measure how far a "
                "stable loop is from instability"
            ),
        }
    response = _siso_response(loop)
    magnitudes = np.abs(np.concatenate([ol, cl, control.zeros(loop)]))
    magnitudes = magnitudes[np.isfinite(magnitudes) & (magnitudes > 0)]
    low, high = (magnitudes.min() / 1e3, magnitudes.max() * 1e3) if magnitudes.size else (1e-3, 1e3)
    w = np.geomspace(low, high, max(200, int(200 * np.log10(high / low))))
    h = response(w)
    gain_crossovers = _roots(lambda x: np.log(np.abs(response(x))), w, np.log(np.abs(h)))
    phase_crossovers = [x for x in _roots(lambda x: response(x).imag, w, h.imag) if response(x).real < 0]
    if not np.any(np.isclose(ol, 0.0)):  # a static gain: L(0) on the negative real axis is a crossover
        dc = complex(np.squeeze(loop(0j)))
        if np.isfinite(dc) and dc.real < 0 and abs(dc.imag) <= 1e-12 * abs(dc):
            phase_crossovers.insert(0, 0.0)
    gm = np.array([-1.0 / response(x).real for x in phase_crossovers])
    pm = np.array([(np.degrees(np.angle(response(x))) % 360.0) - 180.0 for x in gain_crossovers])
    distance = np.abs(1.0 + h)
    i = int(np.argmin(distance))
    bracket = (w[max(i - 1, 0)], w[min(i + 1, w.size - 1)])
    best = optimize.minimize_scalar(
        lambda x: abs(1.0 + response(x)), bounds=bracket, method="bounded", options={"xatol": 1e-12}
    )
    w_sm, sm = (best.x, best.fun) if best.fun < distance[i] else (w[i], distance[i])
    return result | {
        "available": True,
        "gain_margins": gm.tolist(),
        "gain_margins_db": (20.0 * np.log10(gm)).tolist(),
        "phase_crossover_hz": (np.array(phase_crossovers) / (2 * np.pi)).tolist(),
        "phase_margins_deg": pm.tolist(),
        "gain_crossover_hz": (np.array(gain_crossovers) / (2 * np.pi)).tolist(),
        "stability_margin": float(sm),
        "stability_margin_freq_hz": float(w_sm / (2 * np.pi)),
    }


def _siso_response(loop: control.LTI):
    """w (rad/s, scalar or array) -> L(jw), evaluated on the system itself (no polynomial conversion)."""

    def response(w):
        values = np.atleast_1d(np.asarray(w, dtype=float))
        h = np.array([complex(np.squeeze(loop(1j * x))) for x in values])
        return h if np.ndim(w) else h[0]

    return response


def _roots(f, grid: np.ndarray, values: np.ndarray) -> list[float]:
    """The zeros of a continuous f between the grid points where its sampled values change sign."""
    roots = []
    for k in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        roots.append(float(optimize.brentq(f, grid[k], grid[k + 1], xtol=1e-14, rtol=1e-12)))
    roots += [float(x) for x, v in zip(grid, values, strict=True) if v == 0.0]
    return sorted(roots)
