"""The choices the study leaves open, declared once, and named readings of them.

McNeal & Hunt publish the network's free parameters (Tables 1-2) but not its figure, its input and output
mappings or several plant values. Every such choice is an :class:`Unknown` here: either a set of named
alternatives or a continuous range with a reason. A *reading* assigns every unknown a value. The default
reading is the network's :class:`~pipeline.study.balance.BalanceDesign` defaults with the plant FMU's own
parameter values; the other readings live in ``readings.toml`` and set every unknown explicitly.

An experiment names its reading (``[experiment] reading = "..."``, default ``"default"``); its own
``[design]`` and ``[plant]`` sections override single values on top. docs/replication.md gives the
reasoning and each reading's scorecard.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from pipeline.study.balance import STRUCTURE_OPTIONS, WIRING_CHOICES, BalanceDesign

READINGS_FILE = Path(__file__).resolve().parent / "readings.toml"
DEFAULT_READING = "default"

#: Plant unknowns -> the FMU parameters they set (both muscles alike: the network is mirror-symmetric).
PLANT_PARAMETERS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "muscle_steepness_per_mV": ("muscle_cw.steepness", "muscle_ccw.steepness"),
        "moment_arm_m": ("muscle_cw.moment_arm", "muscle_ccw.moment_arm"),
        "muscle_damping_N_s_per_m": ("muscle_cw.damping", "muscle_ccw.damping"),
    }
)


class ReadingError(ValueError):
    """An unknown reading, or a reading value outside its declared alternatives or range."""


@dataclass(frozen=True)
class Unknown:
    """One open choice: named alternatives (``choices``) or a continuous range [low, high].

    target: "design" (a BalanceDesign field of that name) or "plant" (a key of PLANT_PARAMETERS);
    scale: how a screening samples the range ("linear" or "log").
    """

    name: str
    target: str
    reason: str
    unit: str = ""
    choices: tuple = ()
    low: float | None = None
    high: float | None = None
    scale: str = "linear"

    @property
    def is_choice(self) -> bool:
        return bool(self.choices)

    def from_unit(self, u: float):
        """The value at position u in [0, 1] of the range (choices: equal shares of [0, 1])."""
        if not 0.0 <= u <= 1.0:
            raise ReadingError(f"{self.name}: position {u!r} must lie in [0, 1]")
        if self.is_choice:
            return self.choices[min(int(u * len(self.choices)), len(self.choices) - 1)]
        if self.scale == "log":
            return float(math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low))))
        return float(self.low + u * (self.high - self.low))

    def check(self, value, where: str) -> None:
        if self.is_choice:
            if value not in self.choices:
                raise ReadingError(f"{where}: {self.name} = {value!r}; expected one of {list(self.choices)}")
            return
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ReadingError(f"{where}: {self.name} = {value!r} must be a finite number ({self.unit})")
        if not self.low <= value <= self.high:
            raise ReadingError(
                f"{where}: {self.name} = {value!r} {self.unit} lies outside its declared range "
                f"[{self.low}, {self.high}]"
            )


def _choice(name: str, reason: str) -> Unknown:
    return Unknown(name, "design", reason, choices=WIRING_CHOICES[name])


#: Every choice the study leaves open. The wiring alternatives' first entry is the original reconstruction.
UNKNOWNS: tuple[Unknown, ...] = (
    _choice(
        "gain_wiring",
        "The study calls each gain 'the product of a tonic input current and the parameter it "
        "attenuates' and "
        "lists one shared and two per-half '-' synapses per gain circuit (16-17, 32), which fits the FSA "
        "multiplication (disinhibition: more tonic current, more gain); read literally, the tonic neuron "
        "attenuates the product (shunt: more tonic current, less gain).",
    ),
    _choice(
        "differentiator_input",
        "The figure is not available. Hilts et al. 2017 (Living Machines) say the network 'computes the "
        "derivative of the angular position error': the signed error, whose derivative is the angle's (the "
        "reference is constant), or each half's rectified error.",
    ),
    _choice(
        "torque_feedback_target",
        "The Kt circuit's target is not given. Peterka's torque feedback enters as an orientation error "
        "(onto the error neurons); the study says the Sum neurons carry the muscle output.",
    ),
    _choice(
        "torque_feedback_sign",
        "Hilts' thesis (2018) models the proprioceptive loop as 'PD control with a time delay and output "
        "torque positive feedback' (Peterka 2003); the study says only that the Kt circuit 'functions to "
        "minimize steady state errors' and lists excitatory (35, 40) and hyperpolarizing (36, 39) outputs.",
    ),
    Unknown(
        "sum_bias_nA",
        "design",
        "Tonic current of the Sum (motor) neurons: they idle between rest (-60 mV, 0 nA) and the sigmoid's "
        "midpoint V_o = -50 mV (10 nA). The study reports both muscles active throughout (Fig. 4).",
        "nA",
        low=0.0,
        high=10.0,
    ),
    Unknown(
        "theta_gain_nA_per_deg",
        "design",
        "The study maps the angle so that '-R/2 <= theta <= R/2' without saying over which angles: "
        "0.5 nA/deg maps +-20 deg onto +-R/2, 1.25 the joint limit +-8 deg, 5 +-2 deg.",
        "nA/deg",
        low=0.5,
        high=5.0,
        scale="log",
    ),
    Unknown(
        "tension_at_t_max_mV",
        "design",
        "The tension adapter's gain is not given; the FSA convention fills the range R = 20 mV at "
        "the largest "
        "expected signal (T_max). A factor of 4 either way.",
        "mV",
        low=5.0,
        high=40.0,
        scale="log",
    ),
    Unknown(
        "tau_delay_ms",
        "design",
        "Time constant of the torque-feedback low-pass neurons: Peterka-type loop delays of 0.1-0.2 s, "
        "widened to 20-300 ms.",
        "ms",
        low=20.0,
        high=300.0,
        scale="log",
    ),
    Unknown(
        "tau_product_ms",
        "design",
        "'A passive time delay was incorporated ... in the form of lengthened time constants in the feedback "
        "gain loop': the product neurons' time constant, from a standard 5 ms neuron up to 150 ms.",
        "ms",
        low=5.0,
        high=150.0,
        scale="log",
    ),
    Unknown(
        "tau_slow_ms",
        "design",
        "The differentiator's slow time constant (the fast one is 5 ms): its lag difference sets K_D, which "
        "the study does not give; 5-100 ms of lag.",
        "ms",
        low=10.0,
        high=105.0,
        scale="log",
    ),
    Unknown(
        "muscle_steepness_per_mV",
        "plant",
        "'Steepness (530 N/mV) is simply the slope of the sigmoid at V_o': AnimatLab's field value 530 "
        "applied to volts is 0.53 /mV (slope 305 N/mV); the printed slope itself needs 4*530/2300 "
        "= 0.92 /mV.",
        "1/mV",
        choices=(0.53, 0.92),
    ),
    Unknown(
        "moment_arm_m",
        "plant",
        "Not given. Statics need at least 0.029 m (65.5 N*m at 8 deg from 2262 N); human Achilles moment "
        "arms are about 0.04-0.06 m.",
        "m",
        low=0.03,
        high=0.08,
    ),
    Unknown(
        "muscle_damping_N_s_per_m",
        "plant",
        "Not given (AnimatLab's default 1 N*s/m is unusable at these stiffnesses): tension time constants "
        "b/(k_se + k_pe) of 4-68 ms.",
        "N*s/m",
        low=2500.0,
        high=40000.0,
        scale="log",
    ),
)
UNKNOWN_BY_NAME: Mapping[str, Unknown] = MappingProxyType({u.name: u for u in UNKNOWNS})
#: the values of each structure option of the network (balance.STRUCTURE_OPTIONS, docs/sns.md 5.6), over the
#: ranges the human literature gives them: what the fit to people moves (analysis/humanfit.py), and numbers
#: the compiled search path takes as inputs (so that a fit compiles one library, not one per candidate)
STRUCTURE_VALUES: Mapping[str, tuple[Unknown, ...]] = MappingProxyType(
    {
        "transport_delay": (
            Unknown(
                "transport_delay_ms",
                "design",
                "people's sensorimotor delay, 0.1-0.15 s (Peterka 2002; the shipped IC-model tables)",
                "ms",
                low=100.0,
                high=150.0,
            ),
        ),
        "slow_torque_feedback": (
            Unknown(
                "slow_torque_tau_ms",
                "design",
                "the torque feedback's low-pass in Peterka's and Pasma's models, 10-20 s",
                "ms",
                low=10000.0,
                high=20000.0,
            ),
            Unknown(
                "slow_torque_gain", "design", "the path's gain onto the error neuron", "", low=0.05, high=4.0
            ),
        ),
        "vestibular": (
            Unknown(
                "vestibular_gain",
                "design",
                "the graviceptive channel's weight beside the proprioceptive one",
                "",
                low=0.1,
                high=3.0,
            ),
            Unknown(
                "reweighting_ratio",
                "design",
                "the proprioceptive weight's scale at a conflict of R (1: no reweighting)",
                "",
                low=0.05,
                high=1.0,
            ),
            Unknown(
                "reweighting_tau_ms",
                "design",
                "how slowly the conflict (the tilt's size) is sensed",
                "ms",
                low=500.0,
                high=10000.0,
            ),
        ),
    }
)
assert tuple(STRUCTURE_VALUES) == STRUCTURE_OPTIONS
DESIGN_UNKNOWNS = tuple(u.name for u in UNKNOWNS if u.target == "design")
PLANT_UNKNOWNS = tuple(u.name for u in UNKNOWNS if u.target == "plant")


@dataclass(frozen=True)
class Reading:
    """A named assignment of the unknowns: BalanceDesign overrides and plant values."""

    name: str
    description: str
    design: Mapping[str, object]
    plant: Mapping[str, float]

    def plant_start_values(self) -> dict[str, float]:
        """FMU start values of this reading's plant values."""
        return plant_start_values(self.plant)

    def values(self) -> dict[str, object]:
        """Every unknown's value; plant values the reading leaves to the FMU are None."""
        defaults = {f.name: f.default for f in dataclasses.fields(BalanceDesign)}
        return {
            u.name: (
                self.design.get(u.name, defaults[u.name]) if u.target == "design" else self.plant.get(u.name)
            )
            for u in UNKNOWNS
        }

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "values": self.values()}


def plant_start_values(plant: Mapping[str, float]) -> dict[str, float]:
    """FMU start values for plant unknowns (each sets both muscles)."""
    return {fmu_name: float(value) for key, value in plant.items() for fmu_name in PLANT_PARAMETERS[key]}


def check_values(values: Mapping[str, object], where: str) -> None:
    """Refuse unknown names and values outside the declared alternatives or ranges."""
    for name, value in values.items():
        if name not in UNKNOWN_BY_NAME:
            raise ReadingError(f"{where}: {name!r} is not a declared unknown; known: {list(UNKNOWN_BY_NAME)}")
        UNKNOWN_BY_NAME[name].check(value, where)


def split_values(values: Mapping[str, object]) -> tuple[dict, dict]:
    """(design overrides, plant values) of a mapping unknown -> value."""
    design = {k: v for k, v in values.items() if UNKNOWN_BY_NAME[k].target == "design"}
    plant = {k: v for k, v in values.items() if UNKNOWN_BY_NAME[k].target == "plant"}
    return design, plant


def _load_file() -> dict[str, Reading]:
    data = tomllib.loads(READINGS_FILE.read_text())
    readings = {DEFAULT_READING: Reading(DEFAULT_READING, "the network's defaults, the FMU's plant", {}, {})}
    for name, table in data.get("reading", {}).items():
        where = f"{READINGS_FILE}: reading {name!r}"
        table = dict(table)
        description = table.pop("description", "")
        missing = [u.name for u in UNKNOWNS if u.name not in table]
        if missing:
            raise ReadingError(f"{where} must set every unknown; missing {missing}")
        check_values(table, where)
        design, plant = split_values(table)
        readings[name] = Reading(name, description, design, plant)
    return readings


READINGS: Mapping[str, Reading] = MappingProxyType(_load_file())


def get_reading(name: str) -> Reading:
    if name not in READINGS:
        raise ReadingError(f"unknown reading {name!r}; known readings are {sorted(READINGS)}")
    return READINGS[name]
