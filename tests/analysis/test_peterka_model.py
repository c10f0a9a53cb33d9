"""Peterka's IC model against closed forms and independent evaluations.

The block person used here (60 kg, COM 0.80 m, J = 52 kg·m², g = 9.81) is a test fixture standing in for the
plant metadata the pipeline passes in; the product code never holds these numbers.
"""

import json
import math

import control as ct
import numpy as np
import pytest

from analysis.peterka import (
    closed_loop_frequency_response,
    closed_loop_system,
    loop_frequency_response,
    loop_transfer_system,
)
from analysis.peterka_literature import LITERATURE_SETS, PASMA_2017, PASMA_2017_JNER, scaled_peterka_model
from analysis.peterka_parameters import (
    OUTPUT_NAMES,
    ActivationDynamics,
    BodyParameters,
    ControllerParameters,
    PeterkaModel,
)

BLOCK = BodyParameters(mass_kg=60.0, com_height_m=0.80, inertia_kg_m2=52.0, gravity_m_s2=9.81)
MGH = 60.0 * 9.81 * 0.80


def default_model(**kw) -> PeterkaModel:
    return scaled_peterka_model(BLOCK, PASMA_2017, **kw)


# A spread of structural variants used by several tests.
VARIANTS = {
    "default": dict(),
    "active_feedback": dict(torque_feedback_source="active"),
    "wp_0.8": dict(proprioceptive_weight=0.8),
    "activation": dict(include_activation=True),
    "activation_active_wp_0.6": dict(
        include_activation=True, torque_feedback_source="active", proprioceptive_weight=0.6
    ),
}


def dc_gain_closed_form(m: PeterkaModel) -> float:
    """theta_b/theta_ss at s = 0, derived by hand from the block equations (docs/peterka.md).

    Returns inf where the closed loop has a pole at s = 0.
    """
    c = m.controller
    kp, kpas, kt, wp = c.kp_nm_per_rad, c.kpas_nm_per_rad, c.kt_rad_per_nm, c.proprioceptive_weight
    sigma = m.torque_feedback_sign
    mgh = m.body.mass_kg * m.body.gravity_m_s2 * m.body.com_height_m
    loop = 1.0 - sigma * kp * kt
    if m.torque_feedback_source == "corrective":
        num, den = wp * kp + kpas, kp + kpas - mgh * loop
    else:  # multiply through by (1 - sigma K_P K_T)
        num, den = wp * kp + kpas * loop, kp + (kpas - mgh) * loop
    return num / den if abs(den) > 1e-9 * (abs(kp) + mgh) else np.inf


def hand_frf(m: PeterkaModel, f_hz: float) -> dict:
    """All block signals at s = j 2 pi f for a unit platform angle, by solving the block equations.

    Unknowns x = [theta_b, e, u_nc, T_act, T_pas, T_c, z]; this is a direct linear solve, written without
    the closed-form reduction used in analysis.peterka. Also returns the open-loop return ratio, found by
    driving the body with a unit torque injection instead of T_c and with the platform still.
    """
    c = m.controller
    s = 2j * np.pi * f_hz
    mgh = m.body.mass_kg * m.body.gravity_m_s2 * m.body.com_height_m
    nc = c.kp_nm_per_rad + c.kd_nms_per_rad * s
    td = np.exp(-s * c.delay_s)
    act = 1.0
    if m.activation is not None:
        w0, beta = m.activation.natural_frequency_rad_s, m.activation.damping_ratio
        act = w0**2 / (s**2 + 2 * beta * w0 * s + w0**2)
    tf = c.kt_rad_per_nm / (c.tt_s * s + 1.0)
    mt = c.kpas_nm_per_rad + c.bpas_nms_per_rad * s
    kappa = 1.0 if m.torque_feedback_source == "corrective" else 0.0
    sigma = m.torque_feedback_sign
    wp = c.proprioceptive_weight

    def solve(theta_ss, open_loop):
        a = np.zeros((7, 7), complex)
        rhs = np.zeros(7, complex)
        # 0: body  (J s^2 - mgh) theta_b + T_c = 0   (or + w = 0 when open)
        a[0, 0] = m.body.inertia_kg_m2 * s**2 - mgh
        if open_loop:
            rhs[0] = -1.0
        else:
            a[0, 5] = 1.0
        # 1: sensory error e = wp (theta_b - theta_ss) + (1 - wp) theta_b + sigma z
        a[1, [1, 0, 6]] = [1.0, -1.0, -sigma]
        rhs[1] = -wp * theta_ss
        # 2: u_nc = NC e
        a[2, [2, 1]] = [1.0, -nc]
        # 3: T_act = TD A u_nc
        a[3, [3, 2]] = [1.0, -td * act]
        # 4: T_pas = MT (theta_b - theta_ss)
        a[4, [4, 0]] = [1.0, -mt]
        rhs[4] = -mt * theta_ss
        # 5: T_c = T_act + T_pas
        a[5, [5, 3, 4]] = [1.0, -1.0, -1.0]
        # 6: z = TF (T_act + kappa T_pas)
        a[6, [6, 3, 4]] = [1.0, -tf, -tf * kappa]
        return np.linalg.solve(a, rhs)

    x = solve(1.0, open_loop=False)
    x_open = solve(0.0, open_loop=True)
    return {
        "body_angle": x[0],
        "ankle_angle": x[0] - 1.0,
        "ankle_torque": x[5],
        "loop": -x_open[5],
    }


# ------------------------------------------------------------------------------------------------------
# Parameters, scaling, record
# ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mass_kg=-60.0), "mass_kg"),
        (dict(com_height_m=float("nan")), "com_height_m"),
        (dict(gravity_m_s2=-9.81), "gravity_m_s2"),
        (dict(inertia_kg_m2=30.0), "below m\\*h\\^2"),
        (dict(mass_kg="heavy"), "mass_kg"),
    ],
)
def test_body_parameters_refuse_bad_values(kwargs, match):
    good = dict(mass_kg=60.0, com_height_m=0.8, inertia_kg_m2=52.0, gravity_m_s2=9.81)
    with pytest.raises(ValueError, match=match):
        BodyParameters(**{**good, **kwargs})


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(proprioceptive_weight=1.5), "proprioceptive_weight"),
        (dict(tt_s=0.0), "tt_s"),
        (dict(kp_nm_per_rad=-1.0), "kp_nm_per_rad"),
        (dict(delay_s=float("inf")), "delay_s"),
        (dict(delay_s=1e-9), "delay_s must be 0 or at least"),
    ],
)
def test_controller_parameters_refuse_bad_values(change, match):
    with pytest.raises(ValueError, match=match):
        ControllerParameters(**{**PASMA_2017.controller.__dict__, **change})


def test_activation_and_model_refuse_bad_values():
    with pytest.raises(ValueError, match="damping_ratio"):
        ActivationDynamics(16.8, 0.0)
    m = default_model()
    with pytest.raises(ValueError, match="torque_feedback_source"):
        PeterkaModel(m.body, m.controller, torque_feedback_source="total")
    with pytest.raises(ValueError, match="torque_feedback_sign"):
        PeterkaModel(m.body, m.controller, torque_feedback_sign=2)
    with pytest.raises(ValueError, match="unknown literature set"):
        scaled_peterka_model(BLOCK, "peterka2002")


def test_literature_sets_hold_the_published_numbers():
    # Pasma et al. 2017 (Front Comput Neurosci 11:99), Table 1 defaults.
    p = PASMA_2017
    assert (p.subject.mass_kg, p.subject.com_height_m, p.subject.inertia_kg_m2) == (75.0, 0.83, 66.0)
    c = p.controller
    assert (c.kp_nm_per_rad, c.kd_nms_per_rad, c.delay_s) == (943.9, 313.5, 0.097)
    assert (c.kt_rad_per_nm, c.tt_s, c.kpas_nm_per_rad, c.bpas_nms_per_rad) == (0.0018, 17.4, 40.5, 68.8)
    assert p.activation == ActivationDynamics(16.8, 0.99)
    assert "10.3389/fncom.2017.00099" == p.doi
    # JNER 2017, Table 3 (simulation parameters); f0 = 1.48 Hz.
    j = PASMA_2017_JNER
    assert j.controller.kp_nm_per_rad == 908.2 and j.controller.kd_nms_per_rad == 591.7
    assert j.activation.natural_frequency_rad_s == pytest.approx(2 * math.pi * 1.48)
    assert set(LITERATURE_SETS) == {"pasma2017", "pasma2017jner"}


def test_scaling_normalizes_by_mgh():
    m = default_model()
    src = PASMA_2017
    mgh_src = 75.0 * 9.81 * 0.83
    factor = MGH / mgh_src
    c = m.controller
    assert c.kp_nm_per_rad == pytest.approx(943.9 * factor, rel=1e-12)
    assert c.kd_nms_per_rad == pytest.approx(313.5 * factor, rel=1e-12)
    assert c.kpas_nm_per_rad == pytest.approx(40.5 * factor, rel=1e-12)
    assert c.bpas_nms_per_rad == pytest.approx(68.8 * factor, rel=1e-12)
    assert c.kt_rad_per_nm == pytest.approx(0.0018 / factor, rel=1e-12)
    assert c.kp_nm_per_rad / MGH == pytest.approx(src.controller.kp_nm_per_rad / mgh_src, rel=1e-12)
    assert c.kp_nm_per_rad * c.kt_rad_per_nm == pytest.approx(943.9 * 0.0018, rel=1e-12)
    assert (c.delay_s, c.tt_s, c.proprioceptive_weight) == (0.097, 17.4, 1.0)
    assert m.activation is None
    assert default_model(include_activation=True).activation == src.activation


def test_record_is_json_and_names_its_sources():
    m = default_model()
    rec = json.loads(json.dumps(m.to_record()))
    assert rec["provenance"]["source"]["doi"] == "10.3389/fncom.2017.00099"
    assert rec["provenance"]["scaling"]["factor"] == pytest.approx(MGH / (75 * 9.81 * 0.83))
    assert rec["provenance"]["proprioceptive_weight"] == {"used": 1.0, "published": 0.8}
    assert rec["parameters"]["kp_nm_per_rad"] == m.controller.kp_nm_per_rad
    assert rec["body"]["mgh_nm_per_rad"] == pytest.approx(MGH)
    assert rec["structure"]["torque_feedback_sign"] == 1
    assert rec["structure"]["outputs"] == list(OUTPUT_NAMES)
    assert rec["normalized"]["kp_over_mgh"] == pytest.approx(943.9 / (75 * 9.81 * 0.83))
    assert "modifications" not in rec["provenance"]
    changed = m.with_controller(delay_s=0.0).with_controller(kt_rad_per_nm=0.0)
    assert changed.to_record()["provenance"]["modifications"] == [{"delay_s": 0.0}, {"kt_rad_per_nm": 0.0}]
    assert changed.controller.delay_s == 0.0 and m.controller.delay_s == 0.097


# ------------------------------------------------------------------------------------------------------
# DC gain, torque-feedback sign
# ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_dc_gain_matches_closed_form(variant):
    m = default_model(**VARIANTS[variant])
    g0 = dc_gain_closed_form(m)
    exact = closed_loop_frequency_response(m, [1e-9]).complex[:, 0, 0]
    assert exact[0].real == pytest.approx(g0, rel=1e-7)
    assert abs(exact[0].imag) < 1e-6
    assert exact[1].real == pytest.approx(g0 - 1.0, rel=1e-6)
    # Static balance of the body: the corrective torque carries gravity, T_c = m g h theta_b.
    assert exact[2].real == pytest.approx(MGH * g0, rel=1e-6)
    sys = closed_loop_system(m, 6, outputs=("body_angle", "ankle_angle"))
    assert ct.dcgain(sys)[0] == pytest.approx(g0, rel=1e-9)
    assert ct.dcgain(sys)[1] == pytest.approx(g0 - 1.0, rel=1e-8)


def test_unit_torque_feedback_loop_gain_gives_integral_action():
    """K_P K_T = 1 (corrective torque, sigma = +1): PD + TF becomes PID-like, the body follows the platform
    exactly at DC and the ankle-angle error vanishes proportionally to frequency."""
    m = default_model()
    m = m.with_controller(kt_rad_per_nm=1.0 / m.controller.kp_nm_per_rad)
    g = closed_loop_frequency_response(m, [1e-9, 1e-8, 1e-7]).complex
    assert g[0, 0, 0] == pytest.approx(1.0, abs=1e-6)
    ankle = np.abs(g[1, 0, :])
    assert ankle[1] / ankle[0] == pytest.approx(10.0, rel=1e-4)
    assert ankle[2] / ankle[1] == pytest.approx(10.0, rel=1e-3)
    assert ct.poles(closed_loop_system(m)).real.max() < 0


def test_positive_torque_feedback_moves_low_frequency_gain_towards_one():
    m = default_model()
    no_tf = m.with_controller(kt_rad_per_nm=0.0)
    g_pos = dc_gain_closed_form(m)
    g_none = dc_gain_closed_form(no_tf)
    # Without TF the PD loop overshoots the platform at DC: (K_P + K_pas)/(K_P + K_pas - mgh) > 1.
    k_total = m.controller.kp_nm_per_rad + m.controller.kpas_nm_per_rad
    assert g_none == pytest.approx(k_total / (k_total - MGH), rel=1e-12) and g_none > 1.0
    assert abs(g_pos - 1.0) < abs(g_none - 1.0)
    # The same holds below about 0.08 Hz (exact FRF), where the slow TF low-pass still passes; above,
    # the two gains cross (at about 0.082 Hz for these parameters) and TF hardly matters.
    f = np.geomspace(0.002, 0.075, 25)
    gain_pos = np.abs(closed_loop_frequency_response(m, f).frdata[0, 0])
    gain_none = np.abs(closed_loop_frequency_response(no_tf, f).complex[0, 0])
    assert np.all(np.abs(gain_pos - 1.0) < np.abs(gain_none - 1.0))
    # Negative torque feedback with the default gains destabilizes the loop ...
    neg = PeterkaModel(m.body, m.controller, torque_feedback_sign=-1)
    assert ct.poles(closed_loop_system(neg)).real.max() > 0
    # ... and with a small, still stable, K_T it moves the DC gain away from 1.
    small = 0.2 / m.controller.kp_nm_per_rad  # K_P K_T = 0.2
    neg_small = PeterkaModel(
        m.body, m.with_controller(kt_rad_per_nm=small).controller, torque_feedback_sign=-1
    )
    pos_small = PeterkaModel(m.body, m.with_controller(kt_rad_per_nm=small).controller)
    for mm in (neg_small, pos_small):
        assert ct.poles(closed_loop_system(mm)).real.max() < 0
    assert abs(dc_gain_closed_form(neg_small) - 1) > abs(g_none - 1) > abs(dc_gain_closed_form(pos_small) - 1)


# ------------------------------------------------------------------------------------------------------
# Poles of the delay-free loop; Padé poles
# ------------------------------------------------------------------------------------------------------


def cubic_characteristic(m: PeterkaModel) -> np.ndarray:
    """Hand-expanded characteristic polynomial of the delay-free loop without activation (descending)."""
    c = m.controller
    J = m.body.inertia_kg_m2
    kp, kd, kt, tt = c.kp_nm_per_rad, c.kd_nms_per_rad, c.kt_rad_per_nm, c.tt_s
    k, b = c.kpas_nm_per_rad, c.bpas_nms_per_rad
    sg = m.torque_feedback_sign
    q1, q0 = tt - sg * kt * kd, 1.0 - sg * kt * kp
    if m.torque_feedback_source == "corrective":
        return np.array(
            [J * q1, J * q0 + (kd + b) * tt, -MGH * q1 + (kp + k) * tt + kd + b, -MGH * q0 + kp + k]
        )
    return np.array(
        [
            J * q1,
            J * q0 + kd * tt + b * q1,
            -MGH * q1 + kp * tt + kd + k * q1 + b * q0,
            -MGH * q0 + kp + k * q0,
        ]
    )


@pytest.mark.parametrize("source", ["corrective", "active"])
def test_delay_free_poles_match_hand_expanded_cubic(source):
    m = default_model(torque_feedback_source=source).with_controller(delay_s=0.0)
    poles = np.sort_complex(ct.poles(closed_loop_system(m)))
    roots = np.sort_complex(np.roots(cubic_characteristic(m)))
    assert poles.shape == (3,)
    np.testing.assert_allclose(poles, roots, rtol=1e-9)


def polynomial_characteristic(m: PeterkaModel, pade_order: int) -> np.ndarray:
    """Characteristic polynomial from block polynomials (numpy products), Padé delay, any structure."""
    c = m.controller
    pade_num, pade_den = ct.pade(c.delay_s, pade_order) if c.delay_s > 0 else ([1.0], [1.0])
    h_num = np.polymul([c.kd_nms_per_rad, c.kp_nm_per_rad], pade_num)
    h_den = np.asarray(pade_den, float)
    if m.activation is not None:
        w0, beta = m.activation.natural_frequency_rad_s, m.activation.damping_ratio
        h_num = np.polymul(h_num, [w0**2])
        h_den = np.polymul(h_den, [1.0, 2 * beta * w0, w0**2])
    f_num, f_den = [c.kt_rad_per_nm], [c.tt_s, 1.0]
    mt = [c.bpas_nms_per_rad, c.kpas_nm_per_rad]
    p_inv = [m.body.inertia_kg_m2, 0.0, -MGH]
    sg = m.torque_feedback_sign
    q = np.polysub(np.polymul(h_den, f_den), sg * np.polymul(h_num, f_num))
    if m.torque_feedback_source == "corrective":
        # (J s^2 - mgh) Q + (h_n + MT h_d) f_d
        return np.polyadd(np.polymul(p_inv, q), np.polymul(np.polyadd(h_num, np.polymul(mt, h_den)), f_den))
    # (J s^2 - mgh) Q + h_n f_d + MT Q
    return np.polyadd(np.polyadd(np.polymul(p_inv, q), np.polymul(h_num, f_den)), np.polymul(mt, q))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("delay", [False, True])
def test_poles_match_polynomial_characteristic(variant, delay):
    m = default_model(**VARIANTS[variant])
    if not delay:
        m = m.with_controller(delay_s=0.0)
    order = 4
    poles = np.sort_complex(ct.poles(closed_loop_system(m, order)))
    roots = np.sort_complex(np.roots(polynomial_characteristic(m, order)))
    assert poles.shape == roots.shape
    np.testing.assert_allclose(poles, roots, rtol=1e-7)


def test_default_model_is_stable_and_pade_poles_converge():
    m = default_model()
    dominant = []
    for order in range(2, 11):
        p = ct.poles(closed_loop_system(m, order))
        assert p.real.max() < -0.1, order
        slow = p[np.argsort(np.abs(p))][:4]
        dominant.append(np.sort_complex(slow))
    gaps = [np.max(np.abs(d - dominant[-1])) for d in dominant[:-1]]
    assert gaps[0] > gaps[3] > gaps[6]
    assert gaps[-1] < 1e-8


def nyquist_winding(m: PeterkaModel) -> float:
    """Counter-clockwise windings of 1 + L(j omega) around 0 for omega from -inf to inf (exact delay)."""
    # 60 000 points: at 3 kHz the steps are 1.5 Hz, well below the 5 Hz over which the delay turns by pi
    f = np.geomspace(1e-9, 3e3, 60_000)
    lo = loop_frequency_response(m, f).frdata[0, 0]
    assert abs(lo[-1]) < 1e-2  # L -> 0 at high frequency, so arg(1 + L) -> 0 there
    one_plus = 1.0 + lo
    assert abs(one_plus[0].imag) < 1e-4 * abs(one_plus[0])  # real at omega -> 0
    phase = np.unwrap(np.angle(one_plus))
    # Conjugate symmetry: the negative half contributes as much as the positive half.
    return 2.0 * (phase[-1] - phase[0]) / (2.0 * np.pi)


@pytest.mark.parametrize("variant", ["default", "activation"])
def test_exact_delay_loop_is_stable_by_nyquist(variant):
    """Nyquist: the closed loop is stable iff 1 + L winds counter-clockwise once per open-loop RHP pole."""
    m = default_model(**VARIANTS[variant])
    ol = ct.poles(loop_transfer_system(m, 10))
    n_rhp = int(np.sum(ol.real > 0))
    # The body's falling pole sqrt(mgh/J) and, since K_P K_T > 1, an unstable torque-feedback loop.
    assert n_rhp == 2
    assert np.min(np.abs(ol - math.sqrt(MGH / 52.0))) < 1e-9
    assert nyquist_winding(m) == pytest.approx(n_rhp, abs=1e-3)


def test_nyquist_count_detects_an_unstable_loop():
    m = default_model()
    neg = PeterkaModel(m.body, m.controller, torque_feedback_sign=-1)
    n_rhp = int(np.sum(ct.poles(loop_transfer_system(neg, 10)).real > 0))
    z = n_rhp - nyquist_winding(neg)
    assert z == pytest.approx(round(z), abs=1e-3) and round(z) >= 1


# ------------------------------------------------------------------------------------------------------
# Frequency responses
# ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_exact_frf_matches_hand_evaluation(variant):
    m = default_model(**VARIANTS[variant])
    f = np.array([0.0165, 0.1, 0.35, 0.9, 1.6, 2.23])
    frd = closed_loop_frequency_response(m, f)
    assert frd.output_labels == list(OUTPUT_NAMES)
    np.testing.assert_allclose(frd.omega, 2 * np.pi * f)
    loop = loop_frequency_response(m, f).frdata[0, 0]
    for i, fi in enumerate(f):
        ref = hand_frf(m, fi)
        for k, name in enumerate(OUTPUT_NAMES):
            assert frd.complex[k, 0, i] == pytest.approx(ref[name], rel=1e-11), (name, fi)
        assert loop[i] == pytest.approx(ref["loop"], rel=1e-11)


@pytest.mark.parametrize("variant", ["default", "activation"])
def test_pade_frf_agrees_with_exact_below_band_edge_and_degrades_above(variant):
    m = default_model(**VARIANTS[variant])
    band = np.geomspace(0.01, 2.5, 40)
    exact = closed_loop_frequency_response(m, band).complex[:2, 0]
    for order, tol in [(4, 5e-6), (6, 1e-10), (8, 1e-11)]:
        pade = ct.frequency_response(closed_loop_system(m, order), 2 * np.pi * band).complex[:, 0]
        assert np.max(np.abs(pade / exact - 1.0)) < tol, order
    # Beyond the band the error grows with frequency and shrinks with the order.
    hi = np.array([2.5, 5.0, 10.0])
    ex_hi = closed_loop_frequency_response(m, hi).complex[0, 0]
    err = {}
    for order in (2, 4, 6):
        sys = closed_loop_system(m, order, outputs=["body_angle"])
        pa = ct.frequency_response(sys, 2 * np.pi * hi, squeeze=False)
        err[order] = np.abs(pa.complex[0, 0] / ex_hi - 1.0)
        assert np.all(np.diff(err[order]) > 0), order
    assert np.all(err[2] > err[4]) and np.all(err[4] > err[6])


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_pade_delay_phase_error_follows_the_leading_term(n):
    """(n, n) Padé of exp(-s tau) is all-pass with phase error (n!)^2/((2n)!(2n+1)!) x^(2n+1), x = w tau."""
    tau = 0.097
    num, den = ct.pade(tau, n)
    c = math.factorial(n) ** 2 / (math.factorial(2 * n) * math.factorial(2 * n + 1))
    for x in (0.05, 0.1, 0.2):
        w = x / tau
        r = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
        assert abs(r) == pytest.approx(1.0, abs=1e-12)
        err = np.angle(r * np.exp(1j * w * tau))
        assert err == pytest.approx(c * x ** (2 * n + 1), rel=0.01)


def test_two_input_system_gives_the_improper_torque_response():
    m = default_model()
    with pytest.raises(ValueError, match="improper"):
        closed_loop_system(m, outputs=OUTPUT_NAMES)
    sys2 = closed_loop_system(m, 8, outputs=OUTPUT_NAMES, platform_velocity_input=True)
    assert sys2.input_labels == ["platform_angle", "platform_velocity"]
    assert {"body_angle", "body_rate", "torque_feedback_z"} <= set(sys2.state_labels)
    f = np.array([0.05, 0.3, 1.0, 2.2])
    resp = ct.frequency_response(sys2, 2 * np.pi * f).complex
    combined = resp[:, 0, :] + 2j * np.pi * f * resp[:, 1, :]  # platform velocity = s * angle
    exact = closed_loop_frequency_response(m, f).complex[:, 0, :]
    np.testing.assert_allclose(combined, exact, rtol=1e-9)
    # Torque is proper when nothing passes the platform velocity straight through.
    proper = default_model(include_activation=True).with_controller(bpas_nms_per_rad=0.0)
    sys_t = closed_loop_system(proper, outputs=["ankle_torque"])
    np.testing.assert_allclose(
        ct.frequency_response(sys_t, 2 * np.pi * f, squeeze=False).complex[0, 0],
        closed_loop_frequency_response(proper, f).complex[2, 0],
        rtol=1e-9,
    )


def test_loop_transfer_closes_into_the_closed_loop():
    m = default_model(include_activation=True)
    loop = loop_transfer_system(m, 6)
    np.testing.assert_allclose(
        np.sort_complex(ct.poles(ct.feedback(loop, 1))),
        np.sort_complex(ct.poles(closed_loop_system(m, 6))),
        rtol=1e-8,
    )
    f = np.geomspace(0.02, 2.2, 9)
    np.testing.assert_allclose(
        ct.frequency_response(loop, 2 * np.pi * f, squeeze=False).complex[0, 0],
        loop_frequency_response(m, f).frdata[0, 0],
        rtol=1e-9,
    )


def test_jner_set_without_its_vestibular_weight_is_unstable_with_activation():
    """A finding, pinned: the JNER 2017 simulation set (fitted with W = 0.145 and acceleration feedback)
    is stable as a proprioception-only loop without activation dynamics but not with them."""
    plain = scaled_peterka_model(BLOCK, "pasma2017jner")
    with_act = scaled_peterka_model(BLOCK, "pasma2017jner", include_activation=True)
    assert ct.poles(closed_loop_system(plain)).real.max() < 0
    assert ct.poles(closed_loop_system(with_act)).real.max() > 0


@pytest.mark.parametrize("order", [0, -2, 2.5, True, "6"])
def test_bad_pade_order_is_refused(order):
    with pytest.raises(ValueError, match="pade_order"):
        closed_loop_system(default_model(), order)


@pytest.mark.parametrize(
    "freq, match",
    [([0.1, -1.0], "> 0"), ([0.5, 0.2], "strictly increasing"), ([[0.1]], "1-D"), ([0.1, np.nan], "finite")],
)
def test_bad_frequencies_are_refused(freq, match):
    with pytest.raises(ValueError, match=match):
        closed_loop_frequency_response(default_model(), freq)


def test_unknown_output_is_refused():
    with pytest.raises(ValueError, match="unknown"):
        closed_loop_system(default_model(), outputs=["head_angle"])


# ------------------------------------------------------------------------------------------------------
# Property test: random parameter sets
# ------------------------------------------------------------------------------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(
    kp=st.floats(0.5, 3.0),
    kd=st.floats(0.0, 0.8),
    delay=st.one_of(st.just(0.0), st.floats(0.001, 0.25)),
    kpkt=st.floats(0.0, 2.0),
    tt=st.floats(0.5, 40.0),
    kpas=st.floats(0.0, 0.3),
    bpas=st.floats(0.0, 0.3),
    wp=st.floats(0.0, 1.0),
    activation=st.booleans(),
    source=st.sampled_from(["corrective", "active"]),
    sign=st.sampled_from([1, -1]),
)
def test_random_models_agree_with_hand_evaluation(
    kp, kd, delay, kpkt, tt, kpas, bpas, wp, activation, source, sign
):
    """For any parameters (stable or not): exact FRF = hand block solve, Padé DC gain = closed form."""
    gains = dict(
        kp_nm_per_rad=kp * MGH,
        kd_nms_per_rad=kd * MGH,
        delay_s=delay,
        kt_rad_per_nm=kpkt / (kp * MGH),
        tt_s=tt,
        kpas_nm_per_rad=kpas * MGH,
        bpas_nms_per_rad=bpas * MGH,
        proprioceptive_weight=wp,
    )
    m = PeterkaModel(
        BLOCK,
        ControllerParameters(**gains),
        activation=ActivationDynamics(16.8, 0.99) if activation else None,
        torque_feedback_source=source,
        torque_feedback_sign=sign,
    )
    f = np.array([0.03, 0.4, 1.9])
    frd = closed_loop_frequency_response(m, f).complex[:, 0, :]
    for i, fi in enumerate(f):
        ref = hand_frf(m, fi)
        for k, name in enumerate(OUTPUT_NAMES):
            assert frd[k, i] == pytest.approx(ref[name], rel=1e-9, abs=1e-12), name
    g0 = dc_gain_closed_form(m)
    if abs(g0) < 1e4:  # away from a pole at s = 0
        assert ct.dcgain(closed_loop_system(m, 6, outputs=["body_angle"])) == pytest.approx(g0, rel=1e-6)
