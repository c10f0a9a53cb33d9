"""The empirical estimator recovers known linear systems' frequency responses from time series."""

import control as ct
import numpy as np
import pytest

from analysis.frf.bands import peterka_bands
from analysis.frf.compare import rms_log_gain_error_db, rms_phase_error_deg
from analysis.frf.curve import FRFCurve
from analysis.frf.estimate import band_curve, estimate_band_frequency_response, estimate_frequency_response
from analysis.peterka import closed_loop_frequency_response, closed_loop_system
from analysis.peterka_literature import scaled_peterka_model
from analysis.peterka_parameters import OUTPUT_NAMES, BodyParameters
from analysis.stimulus import PRTS, SineSequence, harmonic_frequencies, multisine, sample_times

DT = 0.01
# Known system: a resonant second-order low-pass (1 Hz, zeta 0.2) behind a 0.1 s delay (Padé order 6).
WN, ZETA, TAU = 2 * np.pi * 1.0, 0.2, 0.1
SECOND_ORDER = ct.tf([WN**2], [1.0, 2 * ZETA * WN, WN**2]) * ct.tf(*ct.pade(TAU, 6))


def second_order_exact(f_hz):
    """The known system's FRF with the delay exact (numpy, independent of python-control)."""
    s = 2j * np.pi * np.asarray(f_hz)
    return WN**2 / (s**2 + 2 * ZETA * WN * s + WN**2) * np.exp(-s * TAU)


def simulate(sys, t, u):
    return np.asarray(ct.forced_response(sys, t, u).outputs)


@pytest.fixture(scope="module")
def prts_record():
    st = PRTS(peak_to_peak=np.deg2rad(2.0))
    t = sample_times(4 * st.period_s, DT)
    u = st.position(t)
    return st, t, u, simulate(SECOND_ORDER, t, u)


def test_prts_estimate_recovers_second_order_system_with_delay(prts_record):
    st, t, u, y = prts_record
    est = estimate_frequency_response(t, u, y, st, max_freq_hz=2.25)
    assert est.method == "prts-cycle-average" and est.n_averages == 3
    np.testing.assert_allclose(est.freq_hz, np.arange(1, 136, 2) / 60.5)
    exact = second_order_exact(est.freq_hz)
    # Tolerance: the simulation is exact (the PRTS is piecewise linear with knots on the grid); what
    # remains is aliasing of the sampled input's spectrum, below 0.2 % up to 2.2 Hz at dt = 0.01 s.
    ratio = est.response / exact
    assert np.max(np.abs(np.abs(ratio) - 1.0)) < 2e-3
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 0.15
    assert np.min(est.coherence) > 1.0 - 1e-9
    np.testing.assert_allclose(
        est.input_amplitude[0],
        np.abs(st.position(t[:6050]) @ np.exp(-2j * np.pi * t[:6050] / 60.5)) * 2 / 6050,
        rtol=1e-9,
    )


def test_prts_estimate_recovers_peterka_closed_loop():
    body = BodyParameters(60.0, 0.80, 52.0, 9.81)  # fixture standing in for the plant metadata
    model = scaled_peterka_model(body)
    sys = closed_loop_system(model, 8)
    st = PRTS(peak_to_peak=np.deg2rad(2.0))
    t = sample_times(3 * st.period_s, DT)
    u = st.position(t)
    y = simulate(sys, t, u)
    exact = closed_loop_frequency_response(model, st.excited_freq_hz(2.25))
    for k, name in enumerate(OUTPUT_NAMES[:2]):
        est = estimate_frequency_response(t, u, y[k], st, max_freq_hz=2.25, label=name)
        ref = FRFCurve.from_frd("peterka", exact, output=name)
        assert rms_log_gain_error_db(est, ref) < 0.01
        assert rms_phase_error_deg(est, ref) < 0.05
        assert np.max(np.abs(est.response / ref.response - 1.0)) < 5e-3


@pytest.mark.parametrize("states", [242, 80])
def test_band_estimate_recovers_a_known_system_within_one_percent(states):
    """Peterka's band estimate of a simulated PRTS response (forced_response, Padé delay) against the known
    system: each band's H = G_xy / G_xx is the |U|^2-weighted mean of the exact FRF over its harmonics."""
    st = PRTS(peak_to_peak=np.deg2rad(2.0), states=states)
    t = sample_times(6 * st.period_s, DT)
    u = st.position(t)
    y = simulate(SECOND_ORDER, t, u)
    est = estimate_band_frequency_response(t, u, y, st)
    assert est.method == "prts-peterka-bands" and est.n_averages == 5
    spc = round(st.period_s / DT)
    expected, coherence = [], []
    for band in peterka_bands(st):
        w = np.abs(np.fft.rfft(u[:spc])[band]) ** 2
        h = second_order_exact(band / st.period_s)
        expected.append(np.sum(w * h) / np.sum(w))
        # noise-free, the band's coherence is below 1 only as far as H varies inside the band
        coherence.append(np.abs(np.sum(w * h)) ** 2 / (np.sum(w) * np.sum(w * np.abs(h) ** 2)))
    ratio = est.response / np.array(expected)
    assert np.max(np.abs(ratio - 1.0)) < 0.01  # gain and phase (1 % of a radian is 0.57 deg) together
    # the model side: band_curve averages a model over the bands with the PRTS's analytic input power
    model = band_curve(st, lambda f: ct.frd(second_order_exact(f), 2 * np.pi * f), "known")
    np.testing.assert_allclose(model.freq_hz, est.freq_hz)
    assert np.max(np.abs(model.response / est.response - 1.0)) < 0.01
    np.testing.assert_allclose(est.freq_hz, [np.mean(b) / st.period_s for b in peterka_bands(st)])
    np.testing.assert_allclose(est.coherence, coherence, rtol=1e-3, atol=1e-6)
    assert est.coherence[0] > 1 - 1e-9  # a single-harmonic band


def test_band_frequencies_are_peterkas():
    """The 20 s cycle gives the human data's frequencies; the 60.5 s cycle starts at the fundamental."""
    human = [0.05, 0.15, 0.30, 0.40, 0.55, 0.70, 0.90, 1.10, 1.35, 1.75, 2.20]
    st80 = PRTS(1.0, states=80)
    np.testing.assert_allclose([np.mean(b) / st80.period_s for b in peterka_bands(st80)], human, atol=1e-12)
    st242 = PRTS(1.0)
    bands = peterka_bands(st242)
    assert len(bands) == 17 and bands[0].tolist() == [1] and bands[2].tolist() == [5, 7]
    assert [b.size for b in bands[11:]] == [8, 9, 10, 11, 13, 15]  # the counts of Peterka's recipe


def test_band_confidence_limits_cover_the_true_response():
    """Monte Carlo: with white measurement noise the disk |H - H_est| <= r holds the true response in 95 %
    of repeated experiments (F-distribution limits); the gain (|H| ± r) and phase (± asin(r/|H|)) intervals,
    projections of the disk, hold it at least as often. A frequency-flat system, so that only the noise
    widens the limits (where H varies inside a band the band's coherence drops and they widen further)."""
    st = PRTS(peak_to_peak=np.deg2rad(1.0), states=80)
    t = sample_times(6 * st.period_s, 0.05)
    u = st.position(t)
    gain = 0.7
    rng = np.random.default_rng(7)
    disk, gain_ok, phase_ok = [], [], []
    for _ in range(400):
        est = estimate_band_frequency_response(t, u, gain * u + rng.normal(0.0, 0.2 * np.std(u), u.size), st)
        disk.append(np.abs(est.response - gain) <= est.confidence_radius)
        lo, hi = est.gain_limits
        gain_ok.append((lo <= gain) & (gain <= hi))
        phase_ok.append(np.degrees(np.abs(np.angle(est.response))) <= est.phase_half_width_deg)
    assert 0.94 < np.mean(disk) < 0.965, np.mean(disk)  # 4400 draws: standard error 0.3 %
    assert np.mean(gain_ok) >= np.mean(disk) and np.mean(phase_ok) >= np.mean(disk)
    assert 0.1 < est.coherence[-1] < 0.6 < 0.99 < est.coherence[0]  # the noise matters where the PRTS is weak


def test_multisine_estimate_is_exact_for_analytic_steady_state():
    """u and y synthesized from the exact FRF: the estimator itself must be exact (to rounding)."""
    period = 40.0
    ms = multisine(harmonic_frequencies(0.025, 2.2, period, 25) / period, period, 0.01)
    t = sample_times(3 * period, 0.005)
    f = ms.excited_freq_hz()
    h = second_order_exact(f)
    w = 2 * np.pi * f
    amps, ph = np.array(ms.amplitudes), np.array(ms.phases_rad)
    u = np.sin(np.outer(t, w) + ph) @ amps
    y = np.sin(np.outer(t, w) + ph + np.angle(h)) @ (amps * np.abs(h))
    est = estimate_frequency_response(t, u, y, ms, discard_cycles=0)
    assert est.method == "multisine-cycle-average" and est.n_averages == 3
    np.testing.assert_allclose(est.response, h, rtol=1e-10)
    np.testing.assert_allclose(est.input_amplitude, amps, rtol=1e-10)


def test_multisine_simulated_through_python_control():
    period = 50.0
    ms = multisine(harmonic_frequencies(0.02, 2.2, period, 20) / period, period, np.deg2rad(0.3))
    t = sample_times(3 * period, DT)
    u = ms.position(t)
    y = simulate(SECOND_ORDER, t, u)
    est = estimate_frequency_response(t, u, y, ms)
    ref = FRFCurve.from_system("known", SECOND_ORDER, est.freq_hz)
    # forced_response holds the input linear between samples: a smooth input is seen through a
    # triangle-hold, gain sinc^2(f dt), i.e. an error (pi f dt)^2/3 = 1.6e-3 at 2.2 Hz.
    expected_bias = np.sinc(est.freq_hz * DT) ** 2
    np.testing.assert_allclose(np.abs(est.response / ref.response), expected_bias, rtol=2e-4)
    assert rms_phase_error_deg(est, ref) < 0.05


def test_sine_sequence_estimate():
    freqs = (0.05, 0.2, 0.6, 1.0, 1.7, 2.2)
    seq = SineSequence(freqs, np.deg2rad(1.0), transient_periods=1, analysis_periods=3, min_transient_s=6.0)
    t = sample_times(round(seq.duration_s / DT) * DT + 1.0, DT)
    u = seq.position(t)
    y = simulate(SECOND_ORDER, t, u)
    est = estimate_frequency_response(t, u, y, seq)
    assert est.method == "sine-sequence-fit" and est.n_averages == 3
    np.testing.assert_allclose(est.freq_hz, freqs)
    ref = second_order_exact(est.freq_hz)
    # Transients decay as exp(-zeta wn t) = exp(-1.26 t): after 6 s they are below 1e-3 of the response.
    np.testing.assert_allclose(np.abs(est.response / ref), np.sinc(est.freq_hz * DT) ** 2, rtol=2e-3)
    assert np.max(np.abs(np.degrees(np.angle(est.response / ref)))) < 0.2
    assert np.min(est.coherence) > 0.9999


def test_coherence_drops_with_noise(prts_record):
    st, t, u, y = prts_record
    rng = np.random.default_rng(20240501)
    clean = estimate_frequency_response(t, u, y, st)
    noise_rms = 0.5 * np.std(y)
    noisy = estimate_frequency_response(t, u, y + rng.normal(0.0, noise_rms, y.size), st)
    assert np.min(clean.coherence) > 0.999999
    assert np.median(noisy.coherence) < 0.9
    assert np.all(noisy.coherence <= 1.0 + 1e-12) and np.all(noisy.coherence >= 0.0)
    # Where the response is small (high frequencies), coherence is lowest.
    assert np.mean(noisy.coherence[-10:]) < np.mean(noisy.coherence[:10])
    # One analysis cycle: the coherence is undefined and says so.
    one = estimate_frequency_response(t[: 2 * 6050], u[: 2 * 6050], y[: 2 * 6050], st)
    assert one.n_averages == 1 and np.all(np.isnan(one.coherence))


def test_phase_is_unwrapped_across_large_delays():
    """A 0.8 s delay behind a low-pass: the phase passes -690 deg by 2.2 Hz."""
    tau, tc = 0.8, 0.1
    period = 20.0
    ms = multisine(harmonic_frequencies(0.05, 2.2, period, 25) / period, period, 0.01)
    t = sample_times(2 * period, 0.005)
    f = ms.excited_freq_hz()
    h = np.exp(-2j * np.pi * f * tau) / (1 + 2j * np.pi * f * tc)
    w, amps, ph = 2 * np.pi * f, np.array(ms.amplitudes), np.array(ms.phases_rad)
    u = np.sin(np.outer(t, w) + ph) @ amps
    y = np.sin(np.outer(t, w) + ph + np.angle(h)) @ (amps * np.abs(h))
    est = estimate_frequency_response(t, u, y, ms, discard_cycles=0)
    expected = -360.0 * f * tau - np.degrees(np.arctan(2 * np.pi * f * tc))
    assert expected[-1] < -680.0
    np.testing.assert_allclose(est.phase_deg, expected, atol=1e-6)


def test_phase_error_is_wrapped():
    f = np.array([0.1, 0.2])
    a = FRFCurve.from_arrays("a", f, np.exp(1j * np.radians([179.0, -179.0])))
    b = FRFCurve.from_arrays("b", f, np.exp(1j * np.radians([-179.0, 179.0])))
    assert rms_phase_error_deg(a, b) == pytest.approx(2.0)
    doubled = FRFCurve.from_arrays("c", f, 2.0 * a.response)
    assert rms_log_gain_error_db(doubled, a) == pytest.approx(20 * np.log10(2.0))


# ------------------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_prts():
    st = PRTS(peak_to_peak=0.02)
    t = sample_times(2 * st.period_s, 0.05)
    u = st.position(t)
    return st, t, u, 0.5 * u


def test_refuses_non_uniform_time(short_prts):
    st, t, u, y = short_prts
    t2 = t.copy()
    t2[100] += 0.01
    with pytest.raises(ValueError, match="uniformly sampled"):
        estimate_frequency_response(t2, u, y, st)
    t3 = t.copy()
    t3[50] = t3[49]
    with pytest.raises(ValueError, match="strictly increasing"):
        estimate_frequency_response(t3, u, y, st)


def test_refuses_records_too_short(short_prts):
    st, t, u, y = short_prts
    with pytest.raises(ValueError, match="leaves none"):
        estimate_frequency_response(t[:1200], u[:1200], y[:1200], st)  # 60 s < one cycle
    with pytest.raises(ValueError, match="leaves none"):
        estimate_frequency_response(t, u, y, st, discard_cycles=2)


@pytest.mark.parametrize("which", ["t", "u", "y"])
def test_refuses_nan(short_prts, which):
    st, t, u, y = short_prts
    arrays = {"t": t.copy(), "u": u.copy(), "y": y.copy()}
    arrays[which][77] = np.nan
    with pytest.raises(ValueError, match=f"{which} has a non-finite value .* at index 77"):
        estimate_frequency_response(arrays["t"], arrays["u"], arrays["y"], st)


def test_refuses_other_bad_input(short_prts):
    st, t, u, y = short_prts
    with pytest.raises(ValueError, match="same length"):
        estimate_frequency_response(t, u, y[:-1], st)
    t_bad = sample_times(3 * 60.0, 0.3)  # 60.5 / 0.3 is not an integer
    with pytest.raises(ValueError, match="integer number of samples"):
        estimate_frequency_response(t_bad, st.position(t_bad), st.position(t_bad), st)
    t_slow = sample_times(2 * 60.5, 0.25)  # Nyquist 2 Hz < 2.23 Hz
    with pytest.raises(ValueError, match="Nyquist"):
        estimate_frequency_response(t_slow, st.position(t_slow), st.position(t_slow), st)
    with pytest.raises(ValueError, match="discard_cycles"):
        estimate_frequency_response(t, u, y, st, discard_cycles=-1)
    with pytest.raises(ValueError, match="stimulus must be"):
        estimate_frequency_response(t, u, y, "prts")
    with pytest.raises(ValueError, match="no component"):
        estimate_frequency_response(t, np.zeros_like(u), y, st)
    seq = SineSequence((0.5, 1.0), 0.01)
    ts = sample_times(10.0, 0.01)
    with pytest.raises(ValueError, match="does not apply to a SineSequence"):
        estimate_frequency_response(ts, seq.position(ts), seq.position(ts), seq, discard_cycles=1)
    with pytest.raises(ValueError, match="does not cover"):
        estimate_frequency_response(ts[:500], seq.position(ts[:500]), seq.position(ts[:500]), seq)
    fast = SineSequence((20.0,), 0.01)
    tf = sample_times(1.0, 0.01)
    with pytest.raises(ValueError, match="samples per period"):
        estimate_frequency_response(tf, fast.position(tf), fast.position(tf), fast)
