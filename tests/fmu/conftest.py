"""Fixtures of the FMU tests."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from fmu.runtime import LoadedFmu


@pytest.fixture(scope="module")
def plant(plant_fmu):
    """The plant FMU, extracted once per test module."""
    with LoadedFmu(plant_fmu) as fmu:
        yield fmu


@pytest.fixture(scope="module")
def controllers(controller_fmus):
    """The controller FMUs by FMI version, extracted once per test module."""
    loaded = {v: LoadedFmu(p) for v, p in controller_fmus.items()}
    yield loaded
    for fmu in loaded.values():
        fmu.close()


@dataclass(frozen=True)
class Target:
    """An FMU for the tests of misuse that every FMU of ours must pass, with the names they need."""

    name: str
    fmu: LoadedFmu
    output: str  # a variable to read
    inputs: tuple[dict[str, float], dict[str, float]]  # two input settings that lead to different runs
    input: str  # an input
    parameter: str  # a Real parameter set before initialization
    stored: str  # a state or an input set before initialization, kept as set in the FMU state
    state: str  # a state
    computed: str  # a variable the FMU computes
    out_of_range: tuple[tuple[str, float], ...]  # parameter values outside their ranges


TARGETS = {
    "plant": dict(
        output="body_angle",
        inputs=({"motor_v_cw": -52.0, "motor_v_ccw": -57.0}, {"motor_v_cw": -58.0}),
        input="motor_v_cw",
        parameter="body.mass",
        stored="body.angle",
        state="body.angle",
        computed="ankle_torque",
        out_of_range=(("body.mass", -60.0), ("muscle_cw.width", 0.0), ("muscle_ccw.damping", 0.0)),
    ),
    "controller": dict(
        output="motor_v_cw",
        inputs=({"ankle_angle": 0.05, "tension_cw": 300.0}, {"ankle_angle": -0.03}),
        input="ankle_angle",
        parameter="Kp_exc.g_max",
        stored="ankle_angle",
        state="Kp.V",
        computed="motor_v_cw",
        out_of_range=(("Kp_exc.g_max", -1.0), ("Kt.I_tonic", 1e3), ("sns_step", 0.0)),
    ),
}


@pytest.fixture(scope="module", params=list(TARGETS))
def target(request, plant_fmu, controller_fmu):
    """The plant FMU and the SNS controller FMU in turn, extracted once per test module."""
    path = {"plant": plant_fmu, "controller": controller_fmu}[request.param]
    with LoadedFmu(path) as fmu:
        yield Target(request.param, fmu, **TARGETS[request.param])
