"""Peterka's IC model fitted to FRFs of the Peterka model itself recovers the parameters."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from analysis.frf.curve import FRFCurve
from analysis.frf.estimate import band_curve, estimate_band_frequency_response
from analysis.icfit import PARAMETERS, fit_independent_channel, normalized_parameters
from analysis.peterka import closed_loop_frequency_response, closed_loop_system
from analysis.peterka_literature import scaled_peterka_model
from analysis.peterka_parameters import BodyParameters, ControllerParameters, PeterkaModel
from analysis.stimulus import PRTS, sample_times

BLOCK = BodyParameters(mass_kg=60.0, com_height_m=0.80, inertia_kg_m2=52.0, gravity_m_s2=9.81)
MGH = BLOCK.gravitational_stiffness


def assert_recovered(fit, truth: PeterkaModel, rel: float = 0.05):
    expected = normalized_parameters(truth.controller, MGH)
    for p in PARAMETERS:
        assert fit.normalized[p.symbol] == pytest.approx(expected[p.symbol], rel=rel), p.symbol
    assert fit.stable


def test_fit_recovers_pasma_from_a_simulated_prts_response():
    """End to end: the model simulated on Peterka's 242-state PRTS (forced_response, Padé 8), its FRF
    estimated with Peterka's bands, the model fitted back. At 400 Hz sampling the input's aliasing is
    below 1e-5; at 100 Hz (Peterka's) it is 4e-4 at 2.2 Hz and moves the weakly determined passive
    stiffness by 9 %, a sensitivity the confidence intervals show."""
    truth = scaled_peterka_model(BLOCK)  # Pasma 2017 Table 1 scaled, W_P = 1, no activation
    st = PRTS(np.radians(2.0), 242)
    t = sample_times(6 * st.period_s, 0.0025)
    u = st.position(t)
    y = np.asarray(ct.forced_response(closed_loop_system(truth, 8, outputs=["body_angle"]), t, u).outputs)
    frf = estimate_band_frequency_response(t, u, y, st)
    fit = fit_independent_channel(frf, st, BLOCK)
    assert_recovered(fit, truth)
    assert fit.bands_fitted == 16  # the 2.36 Hz band is above 2.25 Hz
    assert fit.rms_relative_error < 1e-4
    # the passive stiffness is the least determined parameter (its relative interval is the widest)
    widths = {
        p.symbol: np.diff(fit.confidence_intervals[p.symbol])[0] / fit.normalized[p.symbol]
        for p in PARAMETERS
    }
    assert max(widths, key=widths.get) == "K_pas"


def test_fit_recovers_another_subject_from_exact_band_data():
    """A different, stiffer and slower subject, with the 80-state PRTS's 11 bands; the data are the model's
    own band averages (coherence 1), the starts far from the truth."""
    values = dict(
        kp_nm_per_rad=2.2 * MGH,
        kd_nms_per_rad=0.6 * MGH,
        delay_s=0.14,
        kt_rad_per_nm=0.6 / MGH,
        tt_s=8.0,
        kpas_nm_per_rad=0.3 * MGH,
        bpas_nms_per_rad=0.05 * MGH,
    )
    truth = PeterkaModel(BLOCK, ControllerParameters(**values))
    assert np.max(ct.poles(closed_loop_system(truth)).real) < 0  # a subject who stands
    st = PRTS(np.radians(1.0), 80)
    data = band_curve(st, lambda f: closed_loop_frequency_response(truth, f), "data")
    frf = FRFCurve.from_arrays("data", data.freq_hz, data.response, coherence=np.ones(data.freq_hz.size))
    fit = fit_independent_channel(frf, st, BLOCK)
    assert_recovered(fit, truth)
    assert fit.to_record()["parameters"]["K_P"]["bounds_normalized"] == [1.0, 4.0]


def test_noise_widens_the_confidence_intervals():
    truth = scaled_peterka_model(BLOCK)
    st = PRTS(np.radians(1.0), 80)
    clean = band_curve(st, lambda f: closed_loop_frequency_response(truth, f), "clean")
    noise = 1 + 0.05 * np.random.default_rng(3).standard_normal(clean.response.size)
    noisy = FRFCurve.from_arrays(
        "noisy", clean.freq_hz, clean.response * noise, coherence=np.full(clean.freq_hz.size, 0.9)
    )
    fit = fit_independent_channel(noisy, st, BLOCK)
    lo, hi = fit.confidence_intervals["K_P"]
    assert hi - lo > 0.01 and fit.rms_relative_error > 0.01
    assert fit.normalized["K_P"] == pytest.approx(
        normalized_parameters(truth.controller, MGH)["K_P"], rel=0.2
    )


def test_fit_refuses_curves_it_cannot_fit():
    st = PRTS(np.radians(1.0), 80)
    f = np.array([0.05, 0.15, 0.3])
    with pytest.raises(ValueError, match="no coherence"):
        fit_independent_channel(FRFCurve.from_arrays("model", f, np.ones(3)), st, BLOCK)
    with pytest.raises(ValueError, match="too few residuals"):
        fit_independent_channel(FRFCurve.from_arrays("short", f, np.ones(3), coherence=np.ones(3)), st, BLOCK)
