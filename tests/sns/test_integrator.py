"""Accuracy of the integrators on the balance network against a tight-tolerance reference.

The reference is scipy's LSODA (rtol = atol = 1e-11) on the numpy derivative, run segment by segment
over the same piecewise-constant (1 ms) inputs the integrators see, so the comparison measures the
integrator alone. The measured errors are recorded in docs/sns.md.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.sns.network import DT_MS

SEGMENT_MS = 1.0
DURATION_MS = 400.0


def scenario(design, kind: str):
    t = np.arange(0.0, DURATION_MS, SEGMENT_MS)
    if kind == "platform":
        # Like the study's test: sin(t) degrees plus a faster component, moderate tensions.
        phi = np.sin(t / 1000.0) + 0.5 * np.sin(2 * np.pi * t / 1000.0)
        return t, design.input_currents(phi, 200.0 + 100.0 * np.sin(t / 1000.0), 100.0)
    # Brisk: a 2 degree step at t = 0 from upright, then 4 Hz +-3 degree swings and large tensions.
    phi = 2.0 + 3.0 * np.sin(2 * np.pi * t / 250.0)
    return t, design.input_currents(
        phi, 600.0 + 500.0 * np.sin(2 * np.pi * t / 400.0), 300.0 + 250.0 * np.cos(2 * np.pi * t / 300.0)
    )


@pytest.fixture(scope="module")
def references(balance_net, design):
    out = {}
    V0 = balance_net.steady_state(design.input_currents(0.0, 0.0, 0.0))[0]
    for kind in ("platform", "brisk"):
        t, I_app = scenario(design, kind)
        states, v = [V0], V0
        for k in range(len(t)):
            sol = solve_ivp(
                lambda _t, x, current=I_app[k]: balance_net.derivative(x[None], current)[0],
                (0.0, SEGMENT_MS),
                v,
                method="LSODA",
                rtol=1e-11,
                atol=1e-11,
            )
            assert sol.success, sol.message
            v = sol.y[:, -1]
            states.append(v)
        out[kind] = (np.append(t, DURATION_MS), np.vstack([I_app, I_app[-1:]]), V0, np.array(states))
    return out


def max_errors(balance_net, references, kind, method, dt):
    t, I_app, V0, ref = references[kind]
    V = balance_net.simulate_sampled(t, I_app, dt=dt, V0=V0[None], method=method)[:, 0]
    err = np.abs(V - ref)
    motors = [balance_net.index(n) for n in balance_net.spec.outputs.values()]
    return err.max(), err[:, motors].max()


# (scenario, method, dt) -> (bound on the max error over all neurons, bound at the motor neurons), mV.
# Measured at commit time (docs/sns.md): platform exp_euler 0.103/0.103, exp_midpoint 0.0024/0.0024;
# brisk exp_euler 2.32/1.42 (in the D-product neuron KdE during the initial step), exp_midpoint 0.057/0.045.
BOUNDS = {
    ("platform", "exp_euler", DT_MS): (0.15, 0.15),
    ("platform", "exp_midpoint", DT_MS): (0.005, 0.005),
    ("brisk", "exp_euler", DT_MS): (3.0, 2.0),
    ("brisk", "exp_midpoint", DT_MS): (0.08, 0.07),
}


@pytest.mark.parametrize(("kind", "method", "dt"), list(BOUNDS))
def test_accuracy_against_tight_reference(balance_net, references, kind, method, dt):
    worst, motor = max_errors(balance_net, references, kind, method, dt)
    bound_all, bound_motor = BOUNDS[(kind, method, dt)]
    assert worst <= bound_all, f"max error {worst:.3g} mV > {bound_all} mV"
    assert motor <= bound_motor, f"motor error {motor:.3g} mV > {bound_motor} mV"


@pytest.mark.parametrize(("method", "order"), [("exp_euler", 1), ("exp_midpoint", 2)])
def test_convergence_order(balance_net, references, method, order):
    """Halving the step divides the error by 2 (exponential Euler) or 4 (midpoint variant)."""
    coarse, _ = max_errors(balance_net, references, "brisk", method, 0.2)
    fine, _ = max_errors(balance_net, references, "brisk", method, 0.1)
    assert 0.85 * 2**order <= coarse / fine <= 1.15 * 2**order, coarse / fine


def test_the_default_step_is_stiff_for_forward_euler_but_not_for_the_default_integrator(balance_net, design):
    """The stiffest node (a D product, all synapses on) has C_m/G_tot < dt: forward Euler would need
    G_tot dt / C_m < 2 and fails it; exponential Euler stays put on a constant input."""
    name, tau = balance_net.fastest_time_constant()
    assert name.startswith("KdE") and DT_MS / tau > 2.0
    I_app = design.input_currents(6.0, 0.0, 0.0)[None]
    V_star = balance_net.steady_state(I_app)
    V = balance_net.simulate(np.repeat(I_app, 500, axis=0), DT_MS, V0=V_star)
    np.testing.assert_allclose(V[-1], V_star, atol=1e-9)
