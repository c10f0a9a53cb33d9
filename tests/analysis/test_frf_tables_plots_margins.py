"""Comparison helpers, gain/phase tables, Bode figures and loop margins."""

import csv
import math

import control as ct
import numpy as np
import pytest
from matplotlib.figure import Figure

from analysis.bode import bode_figure, save_figure
from analysis.frf.compare import frf_table, rms_log_gain_error_db, rms_phase_error_deg, write_frf_csv
from analysis.frf.curve import FRFCurve, unwrap_phase_deg
from analysis.frf.margins import loop_margins

F = np.geomspace(0.02, 2.2, 12)


def first_order(label, tc=0.2, gain=1.0, coherence=None):
    h = gain / (1 + 2j * np.pi * F * tc)
    return FRFCurve.from_arrays(label, F, h, coherence=coherence)


def test_rms_errors_over_a_band():
    ref = first_order("ref")
    other = FRFCurve.from_arrays(
        "other", F, ref.response * np.where(F < 0.5, 2.0, 1.0) * np.exp(1j * np.radians(10.0))
    )
    assert rms_log_gain_error_db(other, ref, band_hz=(0.01, 0.45)) == pytest.approx(20 * math.log10(2))
    assert rms_log_gain_error_db(other, ref, band_hz=(0.6, 3.0)) == pytest.approx(0.0, abs=1e-12)
    n_low = np.sum(F < 0.5)
    expected = 20 * math.log10(2) * math.sqrt(n_low / F.size)
    assert rms_log_gain_error_db(other, ref) == pytest.approx(expected)
    assert rms_phase_error_deg(other, ref) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="no frequency in band"):
        rms_phase_error_deg(other, ref, band_hz=(5.0, 6.0))
    with pytest.raises(ValueError, match="different frequencies"):
        rms_phase_error_deg(FRFCurve.from_arrays("x", F * 1.01, ref.response), ref)


def test_unwrap_anchor():
    h = np.exp(1j * np.radians([170.0, 190.0, 250.0]))
    np.testing.assert_allclose(unwrap_phase_deg(h), [170.0, 190.0, 250.0])
    np.testing.assert_allclose(unwrap_phase_deg(h, anchor_deg=-180.0), [-190.0, -170.0, -110.0])


def test_phase_relative_to_a_reference_keeps_noisy_points_on_its_branch():
    dense = np.geomspace(0.01, 3.0, 400)
    tau = 0.5
    model = FRFCurve.from_arrays("model", dense, np.exp(-2j * np.pi * dense * tau))
    rng = np.random.default_rng(7)
    true = np.exp(-2j * np.pi * F * tau)
    jitter = np.where(np.arange(F.size) % 2 == 0, 170.0, -170.0)  # large phase noise at every point
    noisy = FRFCurve.from_arrays(
        "emp", F, true * np.exp(1j * np.radians(jitter)) * (1 + 0.1 * rng.standard_normal(F.size))
    )
    expected = -360.0 * F * tau + jitter
    np.testing.assert_allclose(noisy.phase_deg_relative_to(model), expected, atol=1e-6)
    # Plain unwrapping of the same points slips by whole turns.
    assert np.max(np.abs(noisy.phase_deg - expected)) > 300.0
    header, rows = frf_table([FRFCurve.from_arrays("m", F, true), noisy], phase_reference="m")
    np.testing.assert_allclose([r[4] for r in rows], expected, atol=1e-6)
    with pytest.raises(ValueError, match="outside the reference"):
        FRFCurve.from_arrays("wide", [0.001, 0.1], [1.0, 1.0]).phase_deg_relative_to(model)
    with pytest.raises(ValueError, match="phase_reference"):
        frf_table([noisy], phase_reference="nope")
    fig = bode_figure([model, noisy], phase_reference="model")
    np.testing.assert_allclose(fig.axes[1].get_lines()[1].get_ydata(), expected, atol=1e-6)


def test_curve_validation():
    with pytest.raises(ValueError, match="strictly increasing"):
        FRFCurve.from_arrays("a", [0.2, 0.1], [1.0, 1.0])
    with pytest.raises(ValueError, match="label"):
        FRFCurve.from_arrays("has space", [0.1], [1.0])
    with pytest.raises(ValueError, match="non-finite"):
        FRFCurve.from_arrays("a", [0.1], [np.nan])
    band = first_order("a", coherence=np.linspace(0.5, 1.0, F.size)).in_band((0.1, 1.0))
    assert (
        band.freq_hz.min() >= 0.1 and band.freq_hz.max() <= 1.0 and band.coherence.shape == band.freq_hz.shape
    )


def test_curves_from_python_control_objects():
    sys = ct.tf([1.0], [0.2, 1.0])
    c = FRFCurve.from_system("lp", sys, F)
    np.testing.assert_allclose(c.response, 1 / (1 + 0.2j * 2 * np.pi * F), rtol=1e-12)
    frd = ct.frd(np.stack([c.response, 2 * c.response])[:, None, :], 2 * np.pi * F, outputs=["a", "b"])
    np.testing.assert_allclose(FRFCurve.from_frd("b", frd, output="b").response, 2 * c.response)
    with pytest.raises(ValueError, match="unknown output"):
        FRFCurve.from_frd("z", frd, output="z")


def test_the_response_is_python_controls_frd_and_a_model_curve_is_the_tf_at_j_omega():
    """The curve's response is a SISO FrequencyResponseData; one built from a tf is that tf at s = j omega
    (the closed form of a resonant second-order low-pass, not python-control's evaluation)."""
    wn, zeta = 2 * np.pi * 0.7, 0.3
    sys = ct.tf([wn**2], [1.0, 2 * zeta * wn, wn**2])
    c = FRFCurve.from_system("resonant", sys, F)
    assert isinstance(c.frd, ct.FrequencyResponseData) and c.frd.issiso()
    np.testing.assert_array_equal(c.omega, c.frd.omega)
    np.testing.assert_allclose(c.omega, 2 * np.pi * F, rtol=1e-15)
    np.testing.assert_allclose(c.freq_hz, F, rtol=1e-15)
    s = 2j * np.pi * F
    np.testing.assert_allclose(c.response, wn**2 / (s**2 + 2 * zeta * wn * s + wn**2), rtol=1e-12)
    np.testing.assert_array_equal(c.response, c.frd.frdata[0, 0])
    # an estimate keeps its statistics beside the same kind of object, and a sub-band keeps both
    est = FRFCurve.from_arrays("est", F, c.response, coherence=np.linspace(0.5, 1.0, F.size), n_averages=3)
    assert isinstance(est.frd, ct.FrequencyResponseData) and est.method == "model"
    part = est.select(F > 0.5)
    np.testing.assert_array_equal(part.omega, est.omega[F > 0.5])
    np.testing.assert_array_equal(part.coherence, est.coherence[F > 0.5])
    assert part.n_averages == 3
    with pytest.raises(ValueError, match="SISO continuous-time"):
        FRFCurve("mimo", ct.frd(np.ones((2, 1, F.size)), 2 * np.pi * F))
    with pytest.raises(ValueError, match="use from_frd"):
        FRFCurve.from_system("frd", c.frd, F)


def test_table_and_csv(tmp_path):
    a = first_order("peterka")
    b = first_order("empirical", gain=2.0, coherence=np.full(F.size, 0.9))
    header, rows = frf_table([a, b])
    assert header == [
        "freq_hz",
        "peterka_gain_db",
        "peterka_phase_deg",
        "empirical_gain_db",
        "empirical_phase_deg",
    ]
    assert len(rows) == F.size
    np.testing.assert_allclose([r[0] for r in rows], F)
    np.testing.assert_allclose([r[3] - r[1] for r in rows], 20 * math.log10(2.0))
    np.testing.assert_allclose([r[2] for r in rows], -np.degrees(np.arctan(2 * np.pi * F * 0.2)))
    header_c, _ = frf_table([a, b], include_coherence=True)
    assert header_c[-1] == "empirical_coherence" and "peterka_coherence" not in header_c
    path = write_frf_csv(tmp_path / "frequency_response.csv", [a, b])
    with path.open() as fh:
        read = list(csv.reader(fh))
    assert read[0] == header
    np.testing.assert_allclose(np.array(read[1:], dtype=float), np.array(rows), rtol=0, atol=0)
    with pytest.raises(ValueError, match="distinct"):
        frf_table([a, a])
    with pytest.raises(ValueError, match="not on the frequencies"):
        frf_table([a, FRFCurve.from_arrays("c", F * 1.1, a.response)])


def test_bode_figure_overlays_curves_and_saves(tmp_path):
    model = first_order("peterka")
    lin = first_order("sns_linear", tc=0.3)
    emp = first_order("empirical", tc=0.25, coherence=np.linspace(0.6, 1.0, F.size))
    fig = bode_figure([model, lin, emp], title="test", band_hz=(0.017, 2.23))
    assert isinstance(fig, Figure)
    gain_ax, phase_ax, coh_ax = fig.axes
    assert [ln.get_label() for ln in gain_ax.get_lines()] == ["peterka", "sns_linear", "empirical"]
    np.testing.assert_allclose(gain_ax.get_lines()[1].get_ydata(), lin.gain_db)
    np.testing.assert_allclose(phase_ax.get_lines()[2].get_ydata(), emp.phase_deg)
    assert [ln.get_label() for ln in coh_ax.get_lines()] == ["empirical"]
    assert gain_ax.get_xscale() == "log"
    assert gain_ax.get_lines()[2].get_linestyle() == "None"  # empirical as markers
    png, svg = save_figure(fig, tmp_path / "bode")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in svg.read_text()[:2000]
    no_coh = bode_figure([model, lin])
    assert len(no_coh.axes) == 2
    with pytest.raises(ValueError, match="suffix"):
        save_figure(fig, tmp_path / "bode.png")
    with pytest.raises(ValueError, match="unknown curve labels"):
        bode_figure([model], styles={"nope": {}})


def test_loop_margins_match_closed_forms():
    # L = k / (s (s + 1)): no phase crossover; gain crossover w_c^2 = (sqrt(1 + 4 k^2) - 1) / 2.
    k = 4.0
    m = loop_margins(ct.tf([k], [1.0, 1.0, 0.0]))
    wc = math.sqrt((math.sqrt(1 + 4 * k**2) - 1) / 2)
    assert m["phase_margins_deg"] == [pytest.approx(90.0 - math.degrees(math.atan(wc)))]
    assert m["gain_crossover_hz"] == [pytest.approx(wc / (2 * math.pi))]
    assert m["closed_loop_stable"] and m["open_loop_rhp_poles"] == 0
    # L = k / (s + 1)^3: phase crossover at sqrt(3) rad/s, gain margin 8 / k.
    m3 = loop_margins(ct.tf([2.0], [1.0, 3.0, 3.0, 1.0]))
    assert m3["gain_margins"][0] == pytest.approx(4.0)
    assert m3["phase_crossover_hz"][0] == pytest.approx(math.sqrt(3) / (2 * math.pi))
    # Unstable open loop stabilized by feedback: L = 2 / (s - 1).
    mu = loop_margins(ct.tf([2.0], [1.0, -1.0]))
    assert mu["open_loop_rhp_poles"] == 1 and mu["closed_loop_stable"]
    assert mu["closed_loop_max_real_pole"] == pytest.approx(-1.0)
    # ... whose gain may drop to 1/2 (1 + k L(0) = 0 at k = 1/2, at 0 Hz) and never needs a phase crossover
    assert mu["gain_margins"] == [pytest.approx(0.5)] and mu["phase_crossover_hz"] == [0.0]
    # a closed loop that is unstable has no margins, only the reason
    mn = loop_margins(ct.tf([0.5], [1.0, -1.0]))
    assert mn["available"] is False and "unstable at the operating point" in mn["reason"]
    with pytest.raises(ValueError, match="SISO"):
        loop_margins(ct.ss(np.eye(2) * -1, np.eye(2), np.eye(2), np.zeros((2, 2))))
