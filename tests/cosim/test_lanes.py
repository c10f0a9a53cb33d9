"""The SIMD-lanes translation of CasADi functions (pipeline/cosim/lanes.py) evaluates exactly what CasADi
evaluates, and the compiled path's runtime numbers let designs of one wiring share one library."""

from __future__ import annotations

import ctypes
import dataclasses

import casadi as ca
import numpy as np
import pytest

from fmu.compile import compile_shared_library
from pipeline.cosim import compiled, lanes
from pipeline.cosim.compiled import CompiledClosedLoop, runtime_numbers, sns_comm_function
from pipeline.cosim.lanes import lanes_c_source
from pipeline.cosim.master import ClosedLoop
from tests.cosim.common import short_experiment as experiment
from tests.cosim.test_compiled import ANGLE_TOL_DEG, parameter_sets


def _lanes(function: ca.Function, tmp_path, vector_math: bool):
    source = tmp_path / "lanes.c"
    source.write_text(lanes_c_source(function, "f_lanes"))
    library = tmp_path / ("vector.so" if vector_math else "scalar.so")
    flags = compiled.compile_flags() if vector_math else ("-fopenmp-simd",)
    compile_shared_library([source], library, [], hide_symbols=False, extra_flags=flags)
    f = ctypes.CDLL(str(library)).f_lanes
    f.restype = None
    pointers = ctypes.POINTER(ctypes.c_void_p)
    f.argtypes = [pointers, pointers, ctypes.c_long, ctypes.c_long]

    def evaluate(*inputs: np.ndarray, stride: int) -> list[np.ndarray]:
        """Evaluate for the columns of inputs (each nnz x n), in arrays of `stride` lanes."""
        n = inputs[0].shape[1]
        ins = [np.zeros((x.shape[0], stride)) for x in inputs]
        for array, x in zip(ins, inputs, strict=True):
            array[:, :n] = x
        outs = [np.full((function.nnz_out(k), stride), np.nan) for k in range(function.n_out())]
        f(
            (ctypes.c_void_p * len(ins))(*[a.ctypes.data for a in ins]),
            (ctypes.c_void_p * len(outs))(*[a.ctypes.data for a in outs]),
            stride,
            n,
        )
        assert all(np.isnan(o[:, n:]).all() for o in outs)  # lanes beyond n are left alone
        return [o[:, :n] for o in outs]

    return evaluate


def _casadi(function: ca.Function, *inputs: np.ndarray) -> list[np.ndarray]:
    n = inputs[0].shape[1]
    columns = [function(*[x[:, i] for x in inputs]) for i in range(n)]
    columns = [c if isinstance(c, tuple | list) else [c] for c in columns]
    return [np.column_stack([np.asarray(c[k]).ravel() for c in columns]) for k in range(function.n_out())]


def test_every_translated_operation_matches_casadi_bit_for_bit(tmp_path):
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 3)
    a, b = x[0], y[0]
    outputs = [
        a + b, a - b, a * b, a / b, ca.power(ca.fabs(a), b), ca.constpow(ca.fabs(a), 3.5), ca.fmin(a, b),
        ca.fmax(a, b), a < b, a <= b, a == b, a != b, ca.logic_and(a, b), ca.logic_or(a, b),
        ca.if_else(a > 0, b, 0), -a, ca.exp(a), ca.log(ca.fabs(a)), ca.sqrt(ca.fabs(a)), a * a, 1 / a,
        ca.fabs(a), ca.sin(a), ca.cos(a), ca.tanh(a), ca.logic_not(a), x[1] * y[2] + 1.25,
    ]  # fmt: skip
    function = ca.Function("ops", [x, y], [ca.vertcat(*outputs)])
    used = {function.instruction_id(k) for k in range(function.n_instructions())}
    assert set(lanes._BINARY) | set(lanes._UNARY) <= used  # every translation is tried
    rng = np.random.default_rng(1)
    X, Y = rng.normal(size=(3, 21)), rng.normal(size=(3, 21))
    X[0, :3], Y[0, :3] = 0.0, [0.0, 1.0, np.nan]  # ties, and fmin/fmax's NaN rule
    expected = _casadi(function, X, Y)[0]
    got = _lanes(function, tmp_path, vector_math=False)(X, Y, stride=24)[0]
    np.testing.assert_array_equal(got, expected)


def test_an_operation_without_translation_is_refused_by_name():
    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="OP_ATAN2 has no lanes translation"):
        lanes_c_source(ca.Function("f", [x], [ca.atan2(x, 2 * x)]), "f")


@pytest.fixture(scope="module")
def sns_function(plant_fmu):
    with ClosedLoop(plant_fmu, experiment(2.0)) as loop:
        runtime = runtime_numbers(loop)
        values = runtime.values(loop.network, loop.input_map.A)
        yield sns_comm_function(loop, runtime), loop, values


def _sns_inputs(loop, values, n):
    rng = np.random.default_rng(2)
    V = rng.uniform(-70.0, 10.0, size=(loop.network.n_neurons, n))
    y = np.vstack([rng.uniform(-0.1, 0.1, (1, n)), rng.uniform(0, 2300, (2, n)), rng.normal(size=(3, n))])
    p = parameter_sets(loop, n).T
    q = np.tile(values[:, None], (1, n))
    return V, y, p, q


def test_the_sns_step_over_lanes_is_casadis_bit_for_bit_with_scalar_math(sns_function, tmp_path):
    function, loop, values = sns_function
    inputs = _sns_inputs(loop, values, 11)
    expected = _casadi(function, *inputs)
    got = _lanes(function, tmp_path, vector_math=False)(*inputs, stride=16)
    for e, g in zip(expected, got, strict=True):
        np.testing.assert_array_equal(g, e)


def test_the_vector_exponential_moves_the_sns_step_by_rounding_only(sns_function, tmp_path):
    function, loop, values = sns_function
    inputs = _sns_inputs(loop, values, 11)
    expected = _casadi(function, *inputs)
    got = _lanes(function, tmp_path, vector_math=True)(*inputs, stride=16)
    for e, g in zip(expected, got, strict=True):
        np.testing.assert_allclose(g, e, rtol=1e-13, atol=1e-12)


def test_designs_of_one_wiring_share_a_library_and_each_matches_the_python_master(plant_fmu):
    """Two readings' continuous values (the Sum bias, the gains, the time constants) in one library."""
    moved = {"sum_bias_nA": 2.0, "theta_gain_nA_per_deg": 1.3, "tension_at_t_max_mV": 11.0}
    moved |= {"tau_delay_ms": 60.0, "tau_product_ms": 9.0, "tau_slow_ms": 50.0}
    base = experiment(3.0)
    keys = _code_keys_matching_the_master(plant_fmu, base, {}, moved)
    assert keys[0] == keys[1]
    shunt = dataclasses.replace(base, design={**base.design, "gain_wiring": "shunt"})
    with CompiledClosedLoop(plant_fmu, shunt, 1) as loop:
        assert compiled._code_key(loop, loop.runtime) != keys[0]


def test_structured_designs_share_a_library_across_the_structure_values(plant_fmu):
    """The fit to people moves the structure options' values (STRUCTURE_VALUES) with every candidate: they
    are inputs of one library, not constants compiled per candidate, and each design still matches the
    Python master."""
    on = {"transport_delay_ms": 110.0, "slow_torque_tau_ms": 12000.0, "slow_torque_gain": 0.5}
    on |= {"vestibular_gain": 0.5, "reweighting_ratio": 0.5, "reweighting_tau_ms": 2000.0}
    moved = {name: value * 1.2 for name, value in on.items()}
    keys = _code_keys_matching_the_master(plant_fmu, experiment(3.0), on, moved)
    assert keys[0] == keys[1]


def _code_keys_matching_the_master(plant_fmu, base, *design_changes) -> list[str]:
    """The compiled library's key of each design (``base`` with each change), after checking its run
    against the Python master's."""
    keys = []
    for values in design_changes:
        x = dataclasses.replace(base, design={**base.design, **values})
        with ClosedLoop(plant_fmu, x, 2) as python_loop, CompiledClosedLoop(plant_fmu, x, 2) as loop:
            sets = parameter_sets(python_loop, 2)
            expected, got = python_loop.run(sets), loop.run(sets)
            keys.append(compiled._code_key(loop, loop.runtime))
        np.testing.assert_allclose(
            got.data["body_angle_deg"], expected.data["body_angle_deg"], rtol=0, atol=ANGLE_TOL_DEG
        )
    return keys
