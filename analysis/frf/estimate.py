"""The empirical estimator: :func:`estimate_frequency_response`, gain, phase and coherence of a sampled
output ``y(t)`` relative to the sampled input ``u(t)`` for the stimuli of :mod:`analysis.stimulus`:

- periodic stimuli (:class:`~analysis.stimulus.PRTS`, :class:`~analysis.stimulus.Multisine`): the record
  is cut into whole cycles from its first sample, the first ``discard_cycles`` are dropped, and each
  remaining cycle's DFT is taken at the excited harmonics (exact, leakage-free for a periodic steady
  state). With ``U_c, Y_c`` the DFT values of cycle ``c``::

      H = sum_c conj(U_c) Y_c / sum_c |U_c|^2                              (H1 estimate)
      coherence = |sum_c conj(U_c) Y_c|^2 / (sum_c |U_c|^2 * sum_c |Y_c|^2)

  i.e. the magnitude-squared coherence with the cycles as Welch segments (rectangular window, no
  overlap). It is 1 when every cycle gives the same ratio and drops as cycle-to-cycle variability (noise,
  drift, non-stationarity) grows; with K cycles and no true coherence its expected value is about 1/K.
  With a single analysis cycle it is undefined and returned as NaN.
- :class:`~analysis.stimulus.SineSequence`: for every segment, after its transient periods, a least-
  squares fit of ``a cos + b sin + offset`` at the exact segment frequency over each whole period gives
  the complex amplitude per period; the periods are then combined as the cycles above.
"""

from __future__ import annotations

import math

import control
import numpy as np
import scipy.stats

from analysis.frf.bands import peterka_bands
from analysis.frf.curve import FRFCurve
from analysis.stimulus import PRTS, Multisine, SineSequence

_MIN_SAMPLES_PER_PERIOD = 8


def _check_record(t, u, y) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    arrays = {}
    for name, v in (("t", t), ("u", u), ("y", y)):
        a = np.asarray(v, dtype=float)
        if a.ndim != 1:
            raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
        bad = ~np.isfinite(a)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name} has a non-finite value ({a[i]!r}) at index {i}")
        arrays[name] = a
    t, u, y = arrays["t"], arrays["u"], arrays["y"]
    if not (t.size == u.size == y.size):
        raise ValueError(f"t, u and y must have the same length, got {t.size}, {u.size}, {y.size}")
    if t.size < 2:
        raise ValueError(f"need at least 2 samples, got {t.size}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    steps = np.diff(t)
    if not dt > 0 or np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) if np.any(steps <= 0) else 0
        raise ValueError(f"t must be strictly increasing; t[{i}]={t[i]!r}, t[{i + 1}]={t[i + 1]!r}")
    dev = np.abs(steps - dt)
    if np.max(dev) > 1e-6 * dt:
        i = int(np.argmax(dev))
        raise ValueError(
            f"t must be uniformly sampled: step {i} is {steps[i]!r} s but the mean step is {dt!r} s"
            " (resample to a uniform grid first)"
        )
    return t, u, y, float(dt)


def _combine(uc: np.ndarray, yc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H1 estimate and magnitude-squared coherence from per-cycle complex amplitudes (cycles x freqs)."""
    suu = np.sum(np.abs(uc) ** 2, axis=0)
    syy = np.sum(np.abs(yc) ** 2, axis=0)
    suy = np.sum(np.conj(uc) * yc, axis=0)
    h = suy / suu
    if uc.shape[0] < 2:
        coh = np.full(h.shape, np.nan)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            coh = np.abs(suy) ** 2 / (suu * syy)
    return h, coh


def _cycle_spectra(t, u, y, dt, stimulus, discard_cycles, harmonics) -> tuple[np.ndarray, np.ndarray]:
    """DFT values (cycles x harmonics) of u and y in every analysed whole cycle, counted from t[0]."""
    if discard_cycles is None:
        discard_cycles = 1
    if (
        isinstance(discard_cycles, bool)
        or not isinstance(discard_cycles, (int, np.integer))
        or discard_cycles < 0
    ):
        raise ValueError(f"discard_cycles must be an integer >= 0, got {discard_cycles!r}")
    period = stimulus.period_s
    spc_f = period / dt
    spc = int(round(spc_f))
    if abs(spc_f - spc) > 1e-6 * spc_f:
        raise ValueError(
            f"the stimulus period {period!r} s is not an integer number of samples at dt={dt!r} s"
            f" ({spc_f:.6f}); choose dt so that period/dt is an integer"
        )
    n_total = t.size // spc
    n_cycles = n_total - discard_cycles
    if n_cycles < 1:
        raise ValueError(
            f"the record ({t.size * dt:.6g} s) holds {n_total} whole cycle(s) of {period:g} s; discarding"
            f" {discard_cycles} leaves none (need at least {discard_cycles + 1})"
        )
    k = np.asarray(harmonics)
    if np.max(k) >= spc / 2:
        raise ValueError(
            f"harmonic {int(np.max(k))} ({np.max(k) / period:.4g} Hz) is at or above the Nyquist frequency"
            f" {0.5 / dt:.4g} Hz of the record; lower max_freq_hz or sample faster"
        )
    seg = slice(discard_cycles * spc, (discard_cycles + n_cycles) * spc)
    uc = np.fft.rfft(u[seg].reshape(n_cycles, spc), axis=1)[:, k]
    yc = np.fft.rfft(y[seg].reshape(n_cycles, spc), axis=1)[:, k]
    if np.any(np.all(uc == 0.0, axis=0)):
        raise ValueError(f"the input u has no component at {(k[np.all(uc == 0.0, axis=0)] / period)[:3]} Hz")
    return uc, yc


def _estimate_periodic(t, u, y, dt, stimulus, discard_cycles, max_freq_hz, label) -> FRFCurve:
    if isinstance(stimulus, PRTS) and max_freq_hz is None:
        k = np.unique(np.concatenate(peterka_bands(stimulus)))
    else:
        k = stimulus.excited_harmonics(max_freq_hz)
    uc, yc = _cycle_spectra(t, u, y, dt, stimulus, discard_cycles, k)
    spc = int(round(stimulus.period_s / dt))
    amp_u = 2.0 * np.abs(np.mean(uc, axis=0)) / spc
    h, coh = _combine(uc, yc)
    method = "prts-cycle-average" if isinstance(stimulus, PRTS) else "multisine-cycle-average"
    return FRFCurve.from_arrays(
        label,
        k / stimulus.period_s,
        h,
        coherence=coh,
        input_amplitude=amp_u,
        n_averages=uc.shape[0],
        method=method,
    )


def _estimate_sine_sequence(t, u, y, dt, stimulus: SineSequence, max_freq_hz, label) -> FRFCurve:
    rows = []
    t0 = t[0]
    for f, a, b in stimulus.analysis_windows():
        if max_freq_hz is not None and f > max_freq_hz:
            continue
        if f * dt * _MIN_SAMPLES_PER_PERIOD > 1.0:
            raise ValueError(
                f"{f:g} Hz has only {1.0 / (f * dt):.3g} samples per period at dt={dt!r} s; need at least"
                f" {_MIN_SAMPLES_PER_PERIOD}"
            )
        if a < t0 - 1e-9 * dt or b > t[-1] + dt * (1 + 1e-9):
            raise ValueError(
                f"the record [{t0:g}, {t[-1]:g}] s does not cover the analysis window [{a:g}, {b:g}] s of the"
                f" {f:g} Hz segment"
            )
        uc, yc = [], []
        for j in range(stimulus.analysis_periods):
            lo, hi = a + j / f, a + (j + 1) / f
            i0 = max(0, math.ceil((lo - t0) / dt - 1e-9))
            i1 = min(t.size, math.ceil((hi - t0) / dt - 1e-9))
            tt = t[i0:i1]
            x = np.column_stack([np.cos(2 * np.pi * f * tt), np.sin(2 * np.pi * f * tt), np.ones_like(tt)])
            coef, *_ = np.linalg.lstsq(x, np.column_stack([u[i0:i1], y[i0:i1]]), rcond=None)
            uc.append(coef[0, 0] - 1j * coef[1, 0])
            yc.append(coef[0, 1] - 1j * coef[1, 1])
        uc_a, yc_a = np.array(uc)[:, None], np.array(yc)[:, None]
        if np.all(uc_a == 0):
            raise ValueError(f"the input u has no component at {f:g} Hz")
        h, coh = _combine(uc_a, yc_a)
        rows.append((f, h[0], coh[0], abs(np.mean(uc_a))))
    if not rows:
        raise ValueError(f"no segment frequency at or below max_freq_hz={max_freq_hz!r}")
    rows.sort(key=lambda r: r[0])
    f, h, coh, amp = (np.array(c) for c in zip(*rows, strict=True))
    return FRFCurve.from_arrays(
        label,
        f,
        h,
        coherence=coh,
        input_amplitude=amp,
        n_averages=stimulus.analysis_periods,
        method="sine-sequence-fit",
    )


def estimate_frequency_response(
    t,
    u,
    y,
    stimulus: PRTS | Multisine | SineSequence,
    *,
    discard_cycles: int | None = None,
    max_freq_hz: float | None = None,
    label: str = "empirical",
) -> FRFCurve:
    """Empirical frequency response of ``y`` relative to ``u`` at the stimulus frequencies.

    Parameters
    ----------
    t : array_like
        Uniformly spaced, strictly increasing sample times (s).
    u : array_like
        Input samples (e.g. platform angle, rad), same length as ``t``.
    y : array_like
        Output samples (e.g. body angle, rad), same length as ``t``.
    stimulus : PRTS, Multisine or SineSequence
        The stimulus that produced ``u`` (it fixes the frequencies and the cycle/segment layout). For a
        periodic stimulus, ``period_s / dt`` must be an integer; cycles are counted from ``t[0]``. For a
        sine sequence, ``t`` is on the stimulus time base (segment 0 starts at ``t = 0``).
    discard_cycles : int, optional
        Periodic stimuli only: whole cycles dropped at the start as transient (default 1). A sine sequence
        carries its own ``transient_periods``; passing ``discard_cycles`` with one is an error.
    max_freq_hz : float, optional
        Highest frequency reported (default: the odd harmonics inside Peterka's bands for a PRTS
        (:func:`peterka_bands`), every component of a multisine, all segments of a sine sequence).
    label : str
        Label of the returned curve.

    Returns
    -------
    FRFCurve
        ``response`` = H1 estimate (output unit per input unit), ``coherence`` (NaN if only one cycle or
        period is analysed), ``input_amplitude`` and ``n_averages``.
    """
    t, u, y, dt = _check_record(t, u, y)
    if max_freq_hz is not None:
        mf = float(max_freq_hz)
        if not (math.isfinite(mf) and mf > 0):
            raise ValueError(f"max_freq_hz must be finite and > 0, got {max_freq_hz!r}")
    if isinstance(stimulus, (PRTS, Multisine)):
        return _estimate_periodic(t, u, y, dt, stimulus, discard_cycles, max_freq_hz, label)
    if isinstance(stimulus, SineSequence):
        if discard_cycles is not None:
            raise ValueError(
                "discard_cycles does not apply to a SineSequence; its transient_periods set what is discarded"
            )
        return _estimate_sine_sequence(t, u, y, dt, stimulus, max_freq_hz, label)
    raise ValueError(f"stimulus must be a PRTS, Multisine or SineSequence, got {type(stimulus).__name__}")


#: confidence level of the band estimates' limits
CONFIDENCE = 0.95


def estimate_band_frequency_response(
    t, u, y, stimulus: PRTS, *, discard_cycles: int = 1, label: str = "empirical"
) -> FRFCurve:
    """Peterka's FRF estimate of ``y`` relative to ``u`` for a PRTS: band-averaged spectra, H = G_xy / G_xx.

    The record is cut into whole cycles from ``t[0]`` and the first ``discard_cycles`` are dropped. For each
    remaining cycle the DFT of ``u`` and ``y`` at the odd harmonics gives the raw cross and auto spectra
    ``conj(U) Y``, ``|U|^2``, ``|Y|^2``; they are averaged over the cycles and then over the harmonics of
    each band of :func:`peterka_bands`, and

        H = G_xy / G_xx,    coherence = |G_xy|^2 / (G_xx G_yy),
        r = sqrt(2 (1 - coherence) F / (n - 2) * G_yy / G_xx),   n = 2 * cycles * points in the band,

    where F is the 95 % point of the F distribution with (2, n - 2) degrees of freedom: the gain lies in
    ``|H| ± r`` and the phase in ``± asin(r / |H|)`` with 95 % confidence (Peterka's analysis; it counts the
    discarded cycle in n, here only the analysed ones count). The band's frequency is the mean of its
    harmonics' frequencies.

    Parameters
    ----------
    t, u, y : array_like
        As for :func:`estimate_frequency_response`; ``stimulus.period_s / dt`` must be an integer.
    stimulus : PRTS
    discard_cycles : int
        Whole cycles dropped at the start as transient (default 1, as Peterka).
    label : str

    Returns
    -------
    FRFCurve
        One point per band, with ``coherence``, ``confidence_radius`` (NaN where a single-point band has a
        single cycle), ``input_amplitude`` (band mean of the input's harmonic amplitudes) and
        ``n_averages`` (analysed cycles).
    """
    t, u, y, dt = _check_record(t, u, y)
    bands = peterka_bands(stimulus)
    harmonics = np.unique(np.concatenate(bands))
    uc, yc = _cycle_spectra(t, u, y, dt, stimulus, discard_cycles, harmonics)
    n_cycles = uc.shape[0]
    spc = int(round(stimulus.period_s / dt))
    column = {int(k): j for j, k in enumerate(harmonics)}
    gxy_k = np.mean(np.conj(uc) * yc, axis=0)
    gxx_k = np.mean(np.abs(uc) ** 2, axis=0)
    gyy_k = np.mean(np.abs(yc) ** 2, axis=0)
    amp_k = 2.0 * np.abs(np.mean(uc, axis=0)) / spc
    rows = []
    for band in bands:
        j = [column[int(k)] for k in band]
        gxy, gxx, gyy = np.mean(gxy_k[j]), np.mean(gxx_k[j]), np.mean(gyy_k[j])
        coherence = min(abs(gxy) ** 2 / (gxx * gyy), 1.0) if gyy > 0 else math.nan
        dof = 2 * n_cycles * len(band)
        if dof > 2 and math.isfinite(coherence):
            f_point = scipy.stats.f.ppf(CONFIDENCE, 2, dof - 2)
            radius = math.sqrt(2.0 * (1.0 - coherence) * f_point / (dof - 2) * gyy / gxx)
        else:
            radius = math.nan
        rows.append((np.mean(band) / stimulus.period_s, gxy / gxx, coherence, np.mean(amp_k[j]), radius))
    f, h, coh, amp, radius = (np.array(c) for c in zip(*rows, strict=True))
    return FRFCurve.from_arrays(
        label,
        f,
        h,
        coherence=coh,
        input_amplitude=amp,
        n_averages=n_cycles,
        method="prts-peterka-bands",
        confidence_radius=radius,
    )


def band_curve(stimulus: PRTS, model, label: str, output=0, input=0) -> FRFCurve:
    """A model's response averaged over each of Peterka's bands as the estimator averages the data.

    ``model`` is a python-control system, or a function ``freq_hz -> control.FrequencyResponseData`` (for
    responses with an exact delay), evaluated at the bands' odd harmonics; ``output`` and ``input`` pick
    its pair as in :meth:`FRFCurve.from_frd`. Each band's value is the mean of the harmonics' responses
    weighted by the PRTS's input power ``|U_k|^2`` (a flat velocity spectrum held over the states:
    ``sinc^2(f dt) / f^2``), which is what ``G_xy / G_xx`` of a noise-free linear response gives.
    """
    bands = peterka_bands(stimulus)
    harmonics = np.unique(np.concatenate(bands))
    f = harmonics / stimulus.period_s
    if isinstance(model, control.LTI) and not isinstance(model, control.FrequencyResponseData):
        at_harmonics = FRFCurve.from_system(label, model, f, output, input)
    elif callable(model):
        at_harmonics = FRFCurve.from_frd(label, model(f), output, input)
        got = at_harmonics.freq_hz
        if got.shape != f.shape or not np.allclose(got, f, rtol=1e-9, atol=0.0):
            raise ValueError(
                f"model returned a response at {got.size} frequencies ({got[0]:g}..{got[-1]:g} Hz), not at"
                f" the {f.size} harmonics asked for ({f[0]:g}..{f[-1]:g} Hz)"
            )
    else:
        raise ValueError(
            "model must be a python-control system or a function freq_hz -> control.FrequencyResponseData,"
            f" got {type(model).__name__}"
        )
    h = at_harmonics.response
    power = dict(zip(harmonics.tolist(), np.sinc(f * stimulus.state_duration_s) ** 2 / f**2, strict=True))
    value = dict(zip(harmonics.tolist(), h, strict=True))
    rows = []
    for band in bands:
        w = np.array([power[int(k)] for k in band])
        rows.append(
            (np.mean(band) / stimulus.period_s, np.sum(w * [value[int(k)] for k in band]) / np.sum(w))
        )
    freq, resp = (np.array(c) for c in zip(*rows, strict=True))
    return FRFCurve.from_arrays(label, freq, resp, method="model-band-average")
