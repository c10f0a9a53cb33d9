"""The causalized ODE against a hand-derived right-hand side, and the causalizer's refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu.causalize import CausalizationError, causalize
from fmu.modelica import load_model


@pytest.fixture(scope="module")
def plant():
    model = causalize(load_model("BlockPerson"))
    f = model.function("f", {"xdot": model.xdot})
    return model, f


def hand_derived_rhs(t, x, u, p):
    """Block person: inverted pendulum + two linear-Hill muscles + smooth stop, written out by hand."""
    theta, omega = x[0], x[1]
    tensions = {"cw": x[2], "ccw": x[3]}
    voltages = {"cw": u[0], "ccw": u[1]}
    phase = p["platform.angular_frequency"] * t + p["platform.phase"]
    theta_p = p["platform.amplitude"] * math.sin(phase)
    omega_p = p["platform.amplitude"] * p["platform.angular_frequency"] * math.cos(phase)
    phi, phi_dot = theta - theta_p, omega - omega_p
    torque = 0.0
    dtension = {}
    for name, side in (("cw", -1.0), ("ccw", 1.0)):
        q = {k.split(".", 1)[1]: v for k, v in p.items() if k.startswith(f"muscle_{name}.")}
        big_l, d = q["rest_length"], q["moment_arm"]
        length = math.sqrt(big_l**2 + 2 * d**2 * (1 - math.cos(phi)) - 2 * side * d * big_l * math.sin(phi))
        dl_dphi = (d**2 * math.sin(phi) - side * d * big_l * math.cos(phi)) / length
        stretch, stretch_rate = length - big_l, dl_dphi * phi_dot
        sigmoid = q["max_force"] / (
            1 + math.exp(q["steepness"] * (q["half_activation_voltage"] - voltages[name]))
        )
        a_m = max(0.0, sigmoid + q["force_offset"])
        a_l = max(0.0, 1 - (stretch / q["width"]) ** 2)
        kse, kpe, b = q["serial_stiffness"], q["parallel_stiffness"], q["damping"]
        t_int = tensions[name]
        dtension[name] = kse / b * (kpe * stretch + b * stretch_rate - (1 + kpe / kse) * t_int + a_l * a_m)
        torque += -min(max(t_int, 0.0), q["max_tension"]) * dl_dphi
    lim, delta = p["ankle_stop.limit"], p["ankle_stop.transition"]

    def softplus(z):
        return delta * np.logaddexp(0.0, z / delta)

    def logistic(z):
        return 1.0 / (1.0 + math.exp(-z / delta)) if z > -700 * delta else 0.0

    torque += -p["ankle_stop.stiffness"] * (softplus(phi - lim) - softplus(-phi - lim))
    torque += -p["ankle_stop.damping"] * (logistic(phi - lim) + logistic(-phi - lim)) * phi_dot
    m, h = p["body.mass"], p["body.com_height"]
    inertia = m * ((p["body.height"] ** 2 + p["body.depth"] ** 2) / 12 + h**2)
    domega = (m * p["body.gravity"] * h * math.sin(theta) + torque) / inertia
    return np.array([omega, domega, dtension["cw"], dtension["ccw"]])


@settings(max_examples=200, deadline=None)
@given(
    t=st.floats(0, 60),
    theta=st.floats(-0.3, 0.3),
    omega=st.floats(-2, 2),
    t_cw=st.floats(-200, 3000),
    t_ccw=st.floats(-200, 3000),
    v_cw=st.floats(-90, -20),
    v_ccw=st.floats(-90, -20),
)
def test_causalized_ode_equals_hand_derived_rhs(plant, t, theta, omega, t_cw, t_ccw, v_cw, v_ccw):
    model, f = plant
    params = dict(zip(model.parameters, model.parameter_values, strict=True))
    x, u = [theta, omega, t_cw, t_ccw], [v_cw, v_ccw]
    got = np.array(f(t, x, u, model.parameter_values)).ravel()
    expected = hand_derived_rhs(t, x, u, params)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)


def _library(tmp_path, body: str):
    root = tmp_path / "lib"
    (root / "Test").mkdir(parents=True)
    (root / "Test" / "package.mo").write_text('within;\npackage Test "test models"\nend Test;\n')
    (root / "Test" / "M.mo").write_text(f"within Test;\nmodel M\n{body}\nend M;\n")
    return root


def test_structurally_singular_system_is_refused_naming_the_variables(tmp_path):
    lib = _library(tmp_path, "  Real x;\n  Real y;\nequation\n  x = 1;\n  x = 2;")
    with pytest.raises(CausalizationError, match=r"structurally singular") as error:
        causalize(load_model("Test.M", lib))
    message = str(error.value)
    assert "underdetermined unknowns: y;" in message
    assert "(x-1)" in message and "(x-2)" in message


def test_nonaffine_block_is_refused_naming_the_equation(tmp_path):
    lib = _library(
        tmp_path, "  Real x(start = 1, fixed = true);\n  Real y;\nequation\n  der(x) = -y;\n  y*y = x;"
    )
    with pytest.raises(CausalizationError, match=r"nonlinear in their unknowns \(y\)"):
        causalize(load_model("Test.M", lib))


def test_equation_count_mismatch_is_refused(tmp_path):
    lib = _library(tmp_path, "  Real x;\n  Real y;\nequation\n  x = 1;")
    with pytest.raises(CausalizationError, match=r"1 equations for 2 unknowns"):
        causalize(load_model("Test.M", lib))


def test_coupled_linear_block_is_solved(tmp_path):
    # an algebraic loop affine in its unknowns: a 2x2 block of the block triangular form
    lib = _library(
        tmp_path,
        "  Real x(start = 1, fixed = true);\n  Real a;\n  Real b;\nequation\n"
        "  a + 2*b = x;\n  3*a - b = 1;\n  der(x) = a - b;",
    )
    model = causalize(load_model("Test.M", lib))
    f = model.function("f", {"xdot": model.xdot, "z": model.z})
    xdot, z = f(0.0, [2.0], [], [])
    a, b = np.linalg.solve([[1, 2], [3, -1]], [2.0, 1.0])
    np.testing.assert_allclose(
        np.array(z).ravel()[[model.algebraics.index("a"), model.algebraics.index("b")]], [a, b]
    )
    assert float(xdot) == pytest.approx(a - b)
