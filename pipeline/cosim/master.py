"""The co-simulation master: the plant FMU and the batched SNS in closed loop.

Scheme (Jacobi): at each communication point t_k the plant's outputs y_k and the SNS's motor voltages
v_k are exchanged; the FMU advances from t_k to t_k+1 with v_k held, and the SNS advances through
`sns_substeps` steps with the currents from y_k held. Both therefore see the other one communication step
late, 1 ms by default, against the 100 ms of the network's feedback delay. Many parameter sets run in
lockstep: one FMU instance each, one batched SNS state.

The platform is the plant's own (BlockPerson: the experiment's sine, set as FMU parameters) or driven
from outside (BlockPersonDrivenPlatform: an angle and velocity per communication step, held over the step,
e.g. Peterka's PRTS; without one the experiment's sine is held, see held_platform).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from fmu.runtime import LoadedFmu
from fmu.units import conversion_factor
from pipeline.cosim.plant import Failure, PlantBatch
from pipeline.sns.network import CompiledNetwork
from pipeline.study.balance import (
    BalanceDesign,
    build_balance_network,
    check_free_parameters,
    tension_gain_for,
)
from pipeline.study.cost import RunScore, score_run
from pipeline.study.experiment import Experiment, ExperimentError
from pipeline.study.signals import (
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    PLATFORM_INPUTS,
    UNITS,
    InputMap,
    check_units,
    input_map,
)
from pipeline.units import seconds_to_ms

TRAJECTORY_COLUMNS = (
    "time_s",
    "platform_angle_deg",
    "body_angle_deg",
    "ankle_angle_deg",
    "tension_cw_N",
    "tension_ccw_N",
    "motor_v_cw_mV",
    "motor_v_ccw_mV",
    "ankle_torque_Nm",
)
_OUT = {name: i for i, name in enumerate(PLANT_OUTPUTS)}


@dataclass(frozen=True)
class PlantConstants:
    """Plant numbers the controller design, the cost, the experiment checks and the analysis need, read
    from the FMU (the one owner of these numbers)."""

    mass_kg: float
    gravity_m_s2: float
    com_height_m: float
    inertia_kg_m2: float
    moment_arm_m: float
    rest_voltage_mV: float
    #: the ankle stop's limit on |ankle angle| (ankle_stop.limit), rad
    joint_limit_rad: float
    #: the upper limit of either muscle's output tension (max_tension), N
    max_tension_N: float

    @property
    def gravitational_stiffness(self) -> float:
        """m*g*h, N*m/rad."""
        return self.mass_kg * self.gravity_m_s2 * self.com_height_m

    def static_tension(self, angle_rad) -> np.ndarray:
        """Muscle tension that holds the body statically at an absolute angle, N (upright moment arm)."""
        return self.gravitational_stiffness * np.abs(np.sin(angle_rad)) / self.moment_arm_m

    @classmethod
    def from_fmu(cls, fmu: LoadedFmu, start_values: dict[str, float] | None = None) -> PlantConstants:
        """Read the constants from an initialized instance, so calculated parameters come from the FMU.

        start_values: plant parameters to set first (a reading's plant values), name -> value."""
        names = list(PLANT_CONSTANT_NAMES)
        s = fmu.instantiate(name="constants")
        try:
            s.setupExperiment()
            if start_values:
                s.setReal([fmu.vr[n] for n in start_values], [float(v) for v in start_values.values()])
            s.enterInitializationMode()
            s.exitInitializationMode()
            m, g, h, inertia, d_cw, d_ccw, limit, cap_cw, cap_ccw = s.getReal([fmu.vr[n] for n in names])
        finally:
            s.freeInstance()
            s.message_log.close()
        if d_cw != d_ccw:
            raise ValueError(f"the cost assumes equal moment arms; the FMU has {d_cw} and {d_ccw} m")
        if cap_cw != cap_ccw:
            raise ValueError(f"the muscles' tension limits differ in the FMU: {cap_cw} and {cap_ccw} N")
        return cls(m, g, h, inertia, d_cw, fmu.start_value("motor_v_cw"), limit, cap_cw)

    def check_experiment(self, x: Experiment) -> None:
        """Refuse an experiment that this plant cannot run meaningfully: a platform or an initial lean at
        or beyond the joint limit puts the ankle on its stop from the start."""
        limit_deg = math.degrees(self.joint_limit_rad)
        for key, value, ok in (
            ("platform.amplitude_deg", x.platform.amplitude_deg, abs(x.platform.amplitude_deg) <= limit_deg),
            ("initial.body_angle_deg", x.body_angle_deg, abs(x.body_angle_deg) < limit_deg),
        ):
            if not ok:
                bound = "<=" if key.startswith("platform") else "<"
                raise ExperimentError(
                    f"{x.source}: {key} = {value!r} is out of range; expected |value| {bound} {limit_deg:g} "
                    "deg (the plant's joint limit, ankle_stop.limit)"
                )


def held_platform(position, velocity, n_steps: int, step_s: float) -> np.ndarray:
    """A driven platform's inputs (n_steps, 2): angle (rad) and velocity (rad/s) held over each step.

    position, velocity: vectorized functions of time (s). The values are taken at each step's midpoint:
    for a piecewise-linear angle with knots on the steps (a PRTS) that is the step's mean angle and its
    exact velocity.
    """
    t = (np.arange(n_steps) + 0.5) * step_s
    return np.column_stack([position(t), velocity(t)])


@dataclass
class Trajectories:
    """Recorded signals of P runs: `data[name]` has shape (P, T).

    With record_states: `states[name]` (P, T) holds the plant's continuous states and `voltages` (P, T,
    n_neurons) the SNS membrane voltages, at the recorded times.
    """

    time_s: np.ndarray
    data: dict[str, np.ndarray]
    failures: list[Failure | None] = field(default_factory=list)
    states: dict[str, np.ndarray] | None = None
    voltages: np.ndarray | None = None

    def run(self, i: int) -> dict[str, np.ndarray]:
        """The columns of run i, with time."""
        return {"time_s": self.time_s, **{k: v[i] for k, v in self.data.items()}}

    @property
    def n_runs(self) -> int:
        return len(self.failures)


@dataclass
class RunStart:
    """The state of P runs at t = 0: parameters, plant outputs, SNS voltages, motor voltages."""

    free: np.ndarray
    params: object  # pipeline.sns.network.NetworkParams
    y: np.ndarray
    voltages: np.ndarray
    motor: np.ndarray
    passive: bool

    def update_motor(self, network) -> None:
        """Motor voltages from the SNS; passive runs keep the resting potential (no neural drive)."""
        if not self.passive:
            out = network.outputs(self.voltages)
            self.motor[:, 0], self.motor[:, 1] = out["motor_cw"], out["motor_ccw"]


#: the plant numbers PlantConstants reads, in its fields' order
PLANT_CONSTANT_NAMES = (
    "body.mass",
    "body.gravity",
    "body.com_height",
    "body.inertia",
    "muscle_cw.moment_arm",
    "muscle_ccw.moment_arm",
    "ankle_stop.limit",
    "muscle_cw.max_tension",
    "muscle_ccw.max_tension",
)
#: the parameters of a plant that moves its own (sinusoidal) platform
OWN_PLATFORM_PARAMETERS = ("platform.amplitude", "platform.angular_frequency", "platform.phase")
#: the plants the closed loop drives: one moves its own platform, the other takes it as inputs
PLANT_MODELS = ("BalancePlant.Plants.BlockPerson", "BalancePlant.Plants.BlockPersonDrivenPlatform")


def require_balance_plant(fmu: LoadedFmu) -> None:
    """Refuse an FMU that is not a plant the closed loop can drive, naming the file and what was expected:
    FMI 2.0, the muscle voltage inputs, the plant outputs and constants, the initial lean, and a platform
    that is either the plant's own (its parameters) or driven (its inputs)."""

    if fmu.fmi_version != 2:
        raise ValueError(
            f"{fmu.path} is an FMI {fmu.description.fmiVersion} FMU; the closed loop drives FMI 2.0 plants "
            "(the project's FMI 3.0 plants, build/fmu/fmi3/, are for other tools: use build/fmu/"
            f"{fmu.path.name})"
        )

    def has(name: str, causality: str | None) -> bool:
        variable = fmu.variables.get(name)
        return variable is not None and causality in (None, variable.causality)

    # inputs and outputs by causality; the numbers the closed loop reads or sets need only exist
    needed = [(n, "input") for n in PLANT_INPUTS] + [(n, "output") for n in PLANT_OUTPUTS]
    needed += [(n, None) for n in (*PLANT_CONSTANT_NAMES, "body.angle")]
    platform = [(n, None) for n in OWN_PLATFORM_PARAMETERS]
    if not all(has(*p) for p in platform):
        platform = [(n, "input") for n in PLATFORM_INPUTS]
    missing = [n if c is None else f"{n} ({c})" for n, c in needed + platform if not has(n, c)]
    if missing:
        shown = ", ".join(missing[:6]) + (", ..." if len(missing) > 6 else "")
        raise ValueError(
            f"{fmu.path} holds the model {fmu.description.modelName}, not a plant the closed loop can drive: "
            f"expected {PLANT_MODELS[0]} (a sinusoidal platform set by the parameters "
            f"{', '.join(OWN_PLATFORM_PARAMETERS)}) or {PLANT_MODELS[1]} (the platform's "
            f"{' and '.join(PLATFORM_INPUTS)} as inputs), with the muscle voltage inputs; missing {shown}"
        )


class ClosedLoop:
    """Closed-loop runs of one experiment for batches of SNS parameter sets.

    record_states: also record the plant's continuous states and the SNS voltages (for the linearization
    along the visited trajectory).
    """

    def __init__(self, fmu_path, experiment: Experiment, n_sets: int = 1, record_states: bool = False):
        self.experiment = experiment
        self.fmu = LoadedFmu(fmu_path)
        require_balance_plant(self.fmu)
        check_units(self.fmu)
        check_start_values(self.fmu, experiment)
        self.plant_constants = PlantConstants.from_fmu(self.fmu, experiment.plant_start_values())
        self.plant_constants.check_experiment(experiment)
        #: the plant-to-SNS map (pipeline.study.signals.InputMap), the one every evaluation path uses
        self.design, self.input_map, self.network = self.design_of(experiment)
        self.n_sets = n_sets
        self.driven = all(
            name in self.fmu.variables and self.fmu.variables[name].causality == "input"
            for name in PLATFORM_INPUTS
        )
        self.state_names = (
            tuple(d.variable.derivative.name for d in self.fmu.description.derivatives)
            if record_states
            else ()
        )
        self.record_states = record_states
        inputs = PLANT_INPUTS + (PLATFORM_INPUTS if self.driven else ())
        self.plant = PlantBatch(self.fmu, n_sets, inputs, PLANT_OUTPUTS + self.state_names)

    def design_of(self, experiment: Experiment) -> tuple[BalanceDesign, InputMap, CompiledNetwork]:
        """An experiment's design on this plant (its tension gain from T_max), current map and network."""
        base = experiment.balance_design()
        design = dataclasses.replace(base, tension_gain_nA_per_N=tension_gain_for(self.t_max, base))
        return design, input_map(design), CompiledNetwork(build_balance_network(design))

    @property
    def t_max(self) -> float:
        """T_max: the tension that holds the body statically at theta_max (the study's basis), N."""
        return float(self.plant_constants.static_tension(math.radians(self.experiment.cost.theta_max_deg)))

    def check_parameters(self, free):
        """The network parameters of free-parameter vectors (P, n_free), refusing values the network cannot
        take or that lie outside the physiological ranges (pipeline.study.balance.FREE_PARAMETER_RANGES)."""
        check_free_parameters(self.network.spec.free_parameter_names(), free)
        return self.network.parameters(free)

    def start_values(self) -> dict[str, float]:
        return experiment_start_values(self.experiment, driven=self.driven)

    @property
    def n_steps(self) -> int:
        return round(
            seconds_to_ms(self.experiment.duration_s) / self.experiment.simulation.communication_step_ms
        )

    def platform_inputs(self, platform=None) -> np.ndarray | None:
        """The driven platform's inputs (P, n_steps, 2) for a run, checked; None for a plant's own platform.

        platform: (n_steps, 2) for every run or (P, n_steps, 2), angle (rad) and velocity (rad/s) per
        communication step (held_platform); None on a driven plant holds the experiment's sine.
        """
        if not self.driven:
            if platform is not None:
                raise ValueError(
                    f"the plant {self.fmu.path.name} moves its own platform; a platform input needs a plant"
                    f" with the inputs {list(PLATFORM_INPUTS)} (BlockPersonDrivenPlatform)"
                )
            return None
        h_s = self.experiment.simulation.communication_step_s
        if platform is None:
            p = self.experiment.platform
            amplitude, omega = math.radians(p.amplitude_deg), p.angular_frequency_rad_s
            platform = held_platform(
                lambda t: amplitude * np.sin(omega * t + p.phase_rad),
                lambda t: amplitude * omega * np.cos(omega * t + p.phase_rad),
                self.n_steps,
                h_s,
            )
        given = np.asarray(platform, dtype=float)
        expected = (self.n_sets, self.n_steps, len(PLATFORM_INPUTS))
        if given.shape not in (expected, expected[1:]):
            raise ValueError(
                f"the platform input has shape {given.shape}; expected {expected} (runs, steps, angle and"
                f" velocity) or {expected[1:]} for every run"
            )
        platform = np.broadcast_to(given, expected)
        if not np.all(np.isfinite(platform)):
            raise ValueError("the platform input has non-finite values")
        return np.ascontiguousarray(platform)

    def start_run(self, free_parameters=None, plant_overrides=None, platform=None) -> RunStart:
        """Check the parameter sets, initialize every FMU instance and the SNS: the state at t = 0.

        free_parameters: (P, n_free) vectors (None: the design's own values for all); plant_overrides:
        optional sequence of P mappings of extra plant start values, one per run; platform: the checked
        platform inputs (platform_inputs) of a driven plant, whose first step's values are the start values.
        """
        sim = self.experiment.simulation
        if free_parameters is None:  # the design's own values for every run
            free_parameters = np.tile(self.network.spec.free_parameter_defaults(), (self.n_sets, 1))
        free = np.ascontiguousarray(np.atleast_2d(np.asarray(free_parameters, dtype=float)))
        if free.shape[0] != self.n_sets:
            raise ValueError(
                f"this closed loop runs {self.n_sets} parameter sets at once, got {free.shape[0]}"
            )
        params = self.check_parameters(free)
        start = self.start_values()
        overrides = [{}] * self.n_sets if plant_overrides is None else list(plant_overrides)
        if platform is not None:
            first = [
                dict(zip(PLATFORM_INPUTS, map(float, platform[i, 0]), strict=True))
                for i in range(self.n_sets)
            ]
            overrides = [{**f, **o} for f, o in zip(first, overrides, strict=True)]
        y = np.ascontiguousarray(self.plant.start([{**start, **o} for o in overrides], sim.fmu_tolerance))
        voltages = np.ascontiguousarray(self.network.initial_state(params, I_app=self.input_map.currents(y)))
        motor = np.full((self.n_sets, 2), self.plant_constants.rest_voltage_mV)
        passive = self.experiment.controller == "passive"
        run = RunStart(free, params, y, voltages, motor, passive)
        run.update_motor(self.network)
        return run

    def run(self, free_parameters=None, plant_overrides=None, platform=None, progress=None) -> Trajectories:
        """Run the experiment for free-parameter vectors (see start_run); platform: see platform_inputs.

        A run whose plant fails (an FMU error, non-finite values) stops there: its failure is recorded
        and its samples from then on are NaN; the other runs go on. `progress`, if given, is called with
        the simulated time reached (s) at every recorded sample.
        """
        sim = self.experiment.simulation
        h_s = sim.communication_step_s
        dt_sns = sim.communication_step_ms / sim.sns_substeps
        n_steps = self.n_steps
        n_rec = n_steps // sim.record_every + 1
        rec = {name: np.empty((self.n_sets, n_rec)) for name in TRAJECTORY_COLUMNS[1:]}
        states = {name: np.empty((self.n_sets, n_rec)) for name in self.state_names}
        recorded_voltages = (
            np.empty((self.n_sets, n_rec, self.network.n_neurons)) if self.record_states else None
        )
        platform = self.platform_inputs(platform)
        state = self.start_run(free_parameters, plant_overrides, platform)

        def record(j, y):
            record_sample(rec, j, y, state.motor)
            for i, name in enumerate(self.state_names):
                states[name][:, j] = y[:, len(PLANT_OUTPUTS) + i]
            if recorded_voltages is not None:
                recorded_voltages[:, j] = state.voltages

        y, voltages = state.y, state.voltages
        record(0, y)
        for k in range(n_steps):
            # a failed run's plant outputs are NaN from then on, and so are its currents and voltages
            currents = None if state.passive else self.input_map.currents(y)
            inputs = state.motor if platform is None else np.hstack([state.motor, platform[:, k]])
            y = self.plant.step(k * h_s, h_s, inputs)
            if not state.passive:
                for _ in range(sim.sns_substeps):
                    voltages = self.network.step(voltages, currents, state.params, dt=dt_sns)
                state.voltages = voltages
                state.update_motor(self.network)
            if (k + 1) % sim.record_every == 0:
                record((k + 1) // sim.record_every, y)
                if progress is not None:
                    progress((k + 1) * h_s)
        time_s = np.arange(n_rec) * (sim.record_every * h_s)
        return Trajectories(
            time_s=time_s,
            data=rec,
            failures=list(self.plant.failures),
            states=states if self.record_states else None,
            voltages=recorded_voltages,
        )

    def score(self, trajectories: Trajectories) -> list[RunScore]:
        """The cost terms and metrics of every run (NaN for failed runs)."""
        omega = self.experiment.platform.angular_frequency_rad_s
        return [
            score_run(
                trajectories.run(i),
                self.experiment.cost,
                self.plant_constants.static_tension,
                self.t_max,
                omega,
            )
            for i in range(trajectories.n_runs)
        ]

    def close(self) -> None:
        self.plant.close()
        self.fmu.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: the trajectory's plant columns: the plant output and the column's unit
_COLUMN_SOURCES = {
    "platform_angle_deg": ("platform_angle", "deg"),
    "body_angle_deg": ("body_angle", "deg"),
    "ankle_angle_deg": ("ankle_angle", "deg"),
    "tension_cw_N": ("tension_cw", "N"),
    "tension_ccw_N": ("tension_ccw", "N"),
    "ankle_torque_Nm": ("ankle_torque", "N.m"),
}
#: column -> (plant output, factor from the output's unit to the column's)
RECORDED_COLUMNS = {
    column: (output, conversion_factor(UNITS[output], unit))
    for column, (output, unit) in _COLUMN_SOURCES.items()
}


def experiment_start_values(x: Experiment, driven: bool = False) -> dict[str, float]:
    """The plant FMU's start values for an experiment: the initial lean, the reading's plant values, and the
    sine platform's settings unless the plant's platform is driven through its inputs."""
    body = {"body.angle": math.radians(x.body_angle_deg), **x.plant_start_values()}
    if driven:
        return body
    return {
        "platform.amplitude": math.radians(x.platform.amplitude_deg),
        "platform.angular_frequency": x.platform.angular_frequency_rad_s,
        "platform.phase": x.platform.phase_rad,
        **body,
    }


#: the experiment's keys of the plant's start values, and their conversion from the FMU's units
_EXPERIMENT_KEYS = {
    "platform.amplitude": ("platform.amplitude_deg", math.degrees),
    "platform.angular_frequency": ("platform.angular_frequency_rad_s", float),
    "platform.phase": ("platform.phase_rad", float),
    "body.angle": ("initial.body_angle_deg", math.degrees),
}


def check_start_values(fmu: LoadedFmu, x: Experiment) -> None:
    """Refuse an experiment whose plant values lie outside the ranges the FMU declares, naming the key and
    the range in the experiment's units, before any instance is made (the FMU would refuse them anyway)."""
    for name, value in experiment_start_values(x).items():
        variable = fmu.variables.get(name)
        if variable is None:  # a driven plant has no platform parameters
            continue
        low = -math.inf if variable.min is None else float(variable.min)
        high = math.inf if variable.max is None else float(variable.max)
        if not low <= value <= high:
            key, convert = _EXPERIMENT_KEYS.get(name, (f"plant {name}", float))
            raise ValueError(
                f"{x.source}: {key} = {convert(value):.6g} lies outside what the plant {fmu.path.name} "
                f"accepts ({name} in [{convert(low):.6g}, {convert(high):.6g}])"
            )


def record_sample(rec: dict[str, np.ndarray], j: int, y: np.ndarray, motor: np.ndarray) -> None:
    """Write sample j of the trajectory columns from plant outputs y (P, len(PLANT_OUTPUTS)) and motor
    voltages (P, 2)."""
    for column, (output, scale) in RECORDED_COLUMNS.items():
        rec[column][:, j] = y[:, _OUT[output]] * scale
    rec["motor_v_cw_mV"][:, j] = motor[:, 0]
    rec["motor_v_ccw_mV"][:, j] = motor[:, 1]
