"""The plant <-> controller contract, declared once and executed: which FMU variable feeds which side, in
which unit, and how.

Each row names the FMU variable, its unit (checked against the FMU's model description when a closed loop
loads it: check_units) and the SNS side it connects to. The plant-to-SNS rows become one affine map
(InputMap: applied currents I = A @ y + b over the plant outputs y in the FMU's units), built from the
design's transducers (pipeline.study.balance.BalanceDesign.input_transducers: gain and offset per input, in
the design's units) and the unit conversions these rows imply. The Python master, the compiled C loop, the
controller FMU and the linearization all use that one map.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fmu.units import conversion_factor
from pipeline.study.balance import BALANCE_INPUTS, BALANCE_OUTPUTS, VESTIBULAR_INPUT, BalanceDesign


@dataclass(frozen=True)
class Signal:
    name: str
    fmu_variable: str
    unit: str
    sns_side: str
    conversion: str


#: plant -> SNS, in the order of the network's inputs (BALANCE_INPUTS)
PLANT_TO_SNS = (
    Signal(
        "ankle_angle", "ankle_angle", "rad", "theta_now", "I = theta_center_nA + theta_gain_nA_per_deg * deg"
    ),
    Signal("tension_cw", "tension_cw", "N", "tension_cw", "I = tension_gain_nA_per_N * T"),
    Signal("tension_ccw", "tension_ccw", "N", "tension_ccw", "I = tension_gain_nA_per_N * T"),
)

#: plant -> SNS with the vestibular channel (BalanceDesign.vestibular_gain > 0): the body-in-space angle
VESTIBULAR = Signal(
    "body_angle",
    "body_angle",
    "rad",
    VESTIBULAR_INPUT,
    "I = theta_center_nA + theta_gain_nA_per_deg * deg (body in space)",
)

#: SNS -> plant: the motor-neuron membrane voltages, passed through in mV
SNS_TO_PLANT = (
    Signal("motor_cw", "motor_v_cw", "mV", "motor_cw", "V (mV), unchanged"),
    Signal("motor_ccw", "motor_v_ccw", "mV", "motor_ccw", "V (mV), unchanged"),
)

#: stimulus -> plant: the platform angle and velocity of a plant whose platform is driven from outside
#: (BlockPersonDrivenPlatform), held over each communication step
STIMULUS_TO_PLANT = (
    Signal("platform_angle", "platform_angle_in", "rad", "stimulus", "held over each step"),
    Signal("platform_velocity", "platform_velocity_in", "rad/s", "stimulus", "held over each step"),
)

#: further plant outputs the master records, with their units
RECORDED = (
    Signal("platform_angle", "platform_angle", "rad", "record", "trajectory column"),
    Signal("body_angle", "body_angle", "rad", "record", "trajectory column"),
    Signal("ankle_torque", "ankle_torque", "N.m", "record", "trajectory column"),
)

#: the plant outputs read after every communication step
PLANT_OUTPUTS = tuple(s.fmu_variable for s in (*PLANT_TO_SNS, *RECORDED))
PLANT_INPUTS = tuple(s.fmu_variable for s in SNS_TO_PLANT)
PLATFORM_INPUTS = tuple(s.fmu_variable for s in STIMULUS_TO_PLANT)
#: the unit of every plant variable the closed loop exchanges
UNITS = {s.fmu_variable: s.unit for s in (*PLANT_TO_SNS, *RECORDED, *SNS_TO_PLANT, *STIMULUS_TO_PLANT)}

assert tuple(s.sns_side for s in PLANT_TO_SNS) == BALANCE_INPUTS
assert tuple(s.sns_side for s in SNS_TO_PLANT) == tuple(BALANCE_OUTPUTS)
assert VESTIBULAR.fmu_variable in PLANT_OUTPUTS


def plant_to_sns(design: BalanceDesign) -> tuple[Signal, ...]:
    """The plant-to-SNS rows of a design, in the order of its inputs (the vestibular row when it has one)."""
    rows = {s.sns_side: s for s in (*PLANT_TO_SNS, VESTIBULAR)}
    return tuple(rows[name] for name in design.input_names)


@dataclass(frozen=True)
class InputRow:
    """One plant-to-SNS row with its numbers: current (nA) = gain * value + offset, value in `signal.unit`."""

    signal: Signal
    gain: float
    offset: float


@dataclass(frozen=True)
class InputMap:
    """The plant-to-SNS map of one design: applied currents = A @ y + b, y the plant outputs (PLANT_OUTPUTS
    order, FMU units), the currents in the network's input order (nA)."""

    rows: tuple[InputRow, ...]
    A: np.ndarray
    b: np.ndarray

    @cached_property
    def _sources(self) -> tuple[np.ndarray, np.ndarray]:
        """The plant-output column and the gain of each row (A has one entry per row)."""
        columns = np.array([PLANT_OUTPUTS.index(r.signal.fmu_variable) for r in self.rows], dtype=np.intp)
        return columns, self.A[np.arange(len(columns)), columns]

    def currents(self, plant_outputs: np.ndarray) -> np.ndarray:
        """Applied currents (P, n_inputs) nA from plant outputs (P, >= len(PLANT_OUTPUTS)): the first
        columns are PLANT_OUTPUTS (the master appends the plant's states after them).

        Each current is gain * output + offset, elementwise: the same bits for a run in a batch of any
        size (a matrix product with A would leave its arithmetic to the BLAS kernel of the batch's shape)."""
        columns, gains = self._sources
        return plant_outputs[:, columns] * gains + self.b


def input_map(design: BalanceDesign) -> InputMap:
    """The design's plant-to-SNS map: each row's transducer gain (design units) times the conversion from
    the FMU's unit, and its offset."""
    transducers = design.input_transducers()
    signals = plant_to_sns(design)
    rows, a, b = [], np.zeros((len(signals), len(PLANT_OUTPUTS))), np.zeros(len(signals))
    for i, s in enumerate(signals):
        gain, offset, unit = transducers[s.sns_side]
        row = InputRow(s, gain * conversion_factor(s.unit, unit), offset)
        a[i, PLANT_OUTPUTS.index(s.fmu_variable)], b[i] = row.gain, row.offset
        rows.append(row)
    a.setflags(write=False)
    b.setflags(write=False)
    return InputMap(tuple(rows), a, b)


def check_units(fmu) -> None:
    """Refuse an FMU (fmu.runtime.LoadedFmu) whose variables of the contract have other units than these
    rows, naming them: a plant in degrees or kilonewtons would otherwise be read silently wrong."""
    wrong = []
    for name, unit in UNITS.items():
        variable = fmu.variables.get(name)
        if variable is None:
            continue  # require_balance_plant reports what is missing
        declared = variable.unit or (variable.declaredType.unit if variable.declaredType else None)
        if declared != unit:
            wrong.append(f"{name} in {declared!r} (expected {unit!r})")
    if wrong:
        raise ValueError(f"{fmu.path}: the closed loop's variables have other units: {', '.join(wrong)}")
