"""The plant checked against a second engine: the block person on the rotating platform built in OpenSim.

OpenSim (Simbody underneath) is an independent multibody engine. The cross-check builds the plant there
from the FMU's own parameter values (its modelDescription's start values and, for the calculated
parameters, the values an initialized instance reports), runs the same cases in both and compares the body
angle over time:

- **Bodies and joints.** Ground, a platform body on a pin joint at the ankle axis whose coordinate is
  prescribed (Simbody's prescribed motion: the platform's angle, velocity and acceleration come from an
  analytic function, never integrated), and the block person on a second pin joint to the platform, with
  its mass, its centre of mass ``com_height`` above the axis and its inertia about the centre of mass
  (the FMU's inertia about the axis minus the parallel-axis term). Gravity acts on the body's mass.
- **The joint stops.** OpenSim's ``CoordinateLimitForce`` is a different law (a stiffness ramped in over
  a transition region and a damping ramp), so the stops are an ``ExpressionBasedCoordinateForce`` on the
  ankle coordinate with the FMU's expression, the smoothed softplus penalty and the contact-gated damping
  (``AnkleJointStop.mo``), written with the FMU's parameter values.
- **The muscles.** Each is a ``PathActuator`` along a two-point path from the same foot point to the same
  shank point as the FMU's geometry, so OpenSim computes the muscle's length, its direction and therefore
  its moment arm and torque itself. Its tension is prescribed (a ``PrescribedController`` with a natural
  cubic spline through the FMU's tension output). Why prescribed: the linear-Hill tension is the state of
  an ODE (dT/dt = k_se/b·(k_pe·x + b·ẋ − (1 + k_pe/k_se)·T + A)), and OpenSim's force set has no component
  with a user-defined state: the expression-based forces are functions of the coordinates, the path
  length and their rates only, OpenSim's muscles carry their own activation and fibre laws (Thelen,
  Millard, DeGroote–Fregly), and the Python bindings cannot add a component. The muscle law is checked
  separately instead: the same ODE, integrated along OpenSim's own path lengths with the case's voltages,
  must reproduce the FMU's tension (``tension_residual_N``), and OpenSim's path lengths must equal the
  FMU's ``length_*`` outputs (``length_residual_m``).

The cases (``CASES``): a passive fall from a 0.5° lean on a still platform, the study's platform with the
motor neurons at rest, and prescribed motor voltages on the study's platform. The FMU co-simulates with
its own integrator at a tight tolerance; OpenSim integrates with Runge–Kutta–Merson at a tight accuracy and
stops at every output time.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: the FMU's co-simulation tolerance and OpenSim's integrator accuracy of the full cross-check
FMU_TOLERANCE = 1e-12
OPENSIM_ACCURACY = 1e-9
#: the times at which OpenSim stops and both runs are compared
COMPARE_STEP = 1e-3
#: variables the cross-check reads from the FMU run: the comparison's outputs and the calculated parameters
FMU_OUTPUTS = (
    "platform_angle", "body_angle", "ankle_angle", "tension_cw", "tension_ccw", "length_cw", "length_ccw",
    "body.inertia", "muscle_cw.attachment_height", "muscle_ccw.attachment_height",
)  # fmt: skip
MUSCLES = ("muscle_cw", "muscle_ccw")
RESULT_JSON = "crosscheck-opensim.json"
RESULT_MD = "crosscheck-opensim.md"


def _rest(t: np.ndarray) -> np.ndarray:
    return np.full_like(t, -60.0)


def _alternating(sign: float):
    """Motor voltages that alternate the two muscles around half activation (−50 mV ± 3 mV at 0.5 Hz):
    the body is pulled back and forth and meets the stops, with both muscles' tensions varying."""

    def voltage(t: np.ndarray) -> np.ndarray:
        return -50.0 + sign * 3.0 * np.sin(2 * np.pi * 0.5 * t)

    return voltage


@dataclass(frozen=True)
class Case:
    """One comparison: the FMU parameters it changes from their start values, its motor voltages (mV, a
    function of time; each is held over a communication step, as the FMU receives it) and its duration."""

    name: str
    description: str
    stop_time: float
    start_values: dict[str, float] = field(default_factory=dict)
    voltage_cw: Callable[[np.ndarray], np.ndarray] = _rest
    voltage_ccw: Callable[[np.ndarray], np.ndarray] = _rest
    #: the FMU's communication step: its output grid, the knots of the tension splines and the hold of its
    #: voltages. Varying voltages need it short: the FMU holds an input over a step, so the tension bends
    #: at every communication point, which a spline through the samples misses by a bump that grows with
    #: the square of the step (1e-3° of body angle at 1 ms in the `voltages` case, 1e-5° at 0.1 ms)
    fmu_step: float = 1e-3


CASES = {
    c.name: c
    for c in (
        Case(
            "passive_fall",
            "still platform, motor neurons at rest (−60 mV), released at a 0.5° forward lean: the body falls "
            "onto the forward stop",
            3.0,
            {"platform.amplitude": 0.0, "body.angle": math.radians(0.5)},
        ),
        Case(
            "platform",
            "the study's platform (1° at 1 rad/s), motor neurons at rest: the body slumps onto a stop and "
            "rides it",
            10.0,
        ),
        Case(
            "voltages",
            "the study's platform and prescribed motor voltages −50 ± 3 mV at 0.5 Hz in antiphase",
            10.0,
            voltage_cw=_alternating(1.0),
            voltage_ccw=_alternating(-1.0),
            fmu_step=1e-4,
        ),
    )
}


def _grid(stop_time: float, step: float) -> np.ndarray:
    n = round(stop_time / step) if math.isfinite(stop_time) else 0
    if n < 2 or abs(n * step - stop_time) > 1e-9 * stop_time:
        raise ValueError(f"duration {stop_time} s: expected a whole number (at least 2) of {step} s steps")
    return np.linspace(0.0, stop_time, n + 1)


def check_duration(stop_time: float) -> float:
    """A duration, refused unless the grids (every case's FMU grid and the comparison's) end on it."""
    for step in {COMPARE_STEP, *(c.fmu_step for c in CASES.values())}:
        _grid(stop_time, step)
    return stop_time


def _parameters(fmu: Path) -> dict[str, float]:
    """The start values of the FMU's parameters and states, by name."""
    from fmpy import read_model_description

    values = {}
    for v in read_model_description(str(fmu)).modelVariables:
        if v.start is not None and v.type in ("Real", "Float64", "Integer", "Int32"):
            values[v.name] = float(v.start)
    return values


def run_fmu(fmu: Path, case: Case, stop_time: float, tolerance: float) -> dict[str, np.ndarray]:
    """Co-simulate the FMU (its own integrator) on its output grid, the voltages held over each step."""
    from fmpy import simulate_fmu

    t = _grid(stop_time, case.fmu_step)
    signal = np.array(
        list(zip(t, case.voltage_cw(t), case.voltage_ccw(t), strict=True)),
        dtype=[("time", float), ("motor_v_cw", float), ("motor_v_ccw", float)],
    )
    result = simulate_fmu(
        str(fmu),
        fmi_type="CoSimulation",
        stop_time=stop_time,
        output_interval=case.fmu_step,
        start_values=case.start_values,
        input=signal,
        output=list(FMU_OUTPUTS),
        relative_tolerance=tolerance,
    )
    out = {n: np.asarray(result[n], dtype=float) for n in ("time", *FMU_OUTPUTS)}
    if out["time"].shape != t.shape or np.max(np.abs(out["time"] - t)) > 1e-9:
        raise RuntimeError(f"the FMU's output times do not match the {case.fmu_step} s grid of {stop_time} s")
    out["motor_v_cw"], out["motor_v_ccw"] = signal["motor_v_cw"], signal["motor_v_ccw"]
    return out


@dataclass(frozen=True)
class Plant:
    """The plant's values the OpenSim model needs, read from the FMU."""

    values: dict[str, float]

    def __getitem__(self, name: str) -> float:
        return self.values[name]


def plant_values(fmu: Path, case: Case, fmu_run: dict[str, np.ndarray]) -> Plant:
    """Start values with the case's changes, and the calculated parameters the FMU reported."""
    values = _parameters(fmu) | dict(case.start_values)
    for name in ("body.inertia", "muscle_cw.attachment_height", "muscle_ccw.attachment_height"):
        values[name] = float(fmu_run[name][0])
    return Plant(values)


def stop_expression(p: Plant) -> str:
    """The ankle stop's torque on the body (AnkleJointStop.mo) as a Lepton expression of the ankle
    coordinate q and its rate qdot, with the FMU's parameter values."""
    lim, k, c, d = (repr(p[f"ankle_stop.{n}"]) for n in ("limit", "stiffness", "damping", "transition"))
    pen_ccw = f"(max(q-{lim},0)+{d}*log(1+exp(-abs(q-{lim})/{d})))"
    pen_cw = f"(max(-q-{lim},0)+{d}*log(1+exp(-abs(q+{lim})/{d})))"
    contact = f"(1+0.5*tanh((q-{lim})/(2*{d}))+0.5*tanh((-q-{lim})/(2*{d})))"
    return f"-{k}*({pen_ccw}-{pen_cw})-{c}*{contact}*qdot"


def _side_sign(p: Plant, muscle: str) -> float:
    side = int(p[f"{muscle}.side"])
    if side not in (1, 2):
        raise ValueError(f"{muscle}.side = {side}: expected 1 (posterior) or 2 (anterior)")
    return 2.0 * side - 3.0


def _spline(x: np.ndarray, y: np.ndarray):
    """OpenSim's natural cubic spline (SimmSpline) through the points. Read from its XML form: adding the
    points one by one refits the spline at each, quadratic in their number (30 s for 30,000 points)."""
    import tempfile

    import opensim as osim

    def numbers(values: np.ndarray) -> str:
        return " ".join(repr(float(v)) for v in values)

    document = (
        '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000">\n'
        f'<SimmSpline name="tension">\n<x>{numbers(x)}</x>\n<y>{numbers(y)}</y>\n</SimmSpline>\n'
        "</OpenSimDocument>\n"
    )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "tension.xml"
        path.write_text(document)
        spline = osim.SimmSpline.safeDownCast(osim.Function.makeObjectFromFile(str(path)))
    if spline is None or spline.getNumberOfPoints() != len(x):
        raise RuntimeError(f"OpenSim did not read the {len(x)} points of a tension spline")
    return spline


def build_model(p: Plant, tension_time: np.ndarray, tensions: dict[str, np.ndarray]):
    """The OpenSim model of the plant, the muscles' tensions prescribed as functions of time.

    Axes: y up, z out of the sagittal plane towards the subject's left, the subject facing −x, so that a
    positive rotation about z (a PinJoint's coordinate) is the project's positive, counter-clockwise angle
    seen from the left side: a forward lean."""
    import opensim as osim

    osim.Logger.setLevelString("Warn")
    mass, com = p["body.mass"], p["body.com_height"]
    model = osim.Model()
    model.setName("BlockPersonOpenSim")
    model.setGravity(osim.Vec3(0, -p["body.gravity"], 0))
    # the platform's mass does not enter the body's motion: its motion is prescribed
    platform = osim.Body("platform", 1.0, osim.Vec3(0), osim.Inertia(1.0, 1.0, 1.0))
    # only the inertia about the pin's z axis enters a planar motion; the others only need to be valid
    izz = p["body.inertia"] - mass * com**2
    body = osim.Body("body", mass, osim.Vec3(0, com, 0), osim.Inertia(izz, izz, izz))
    model.addBody(platform)
    model.addBody(body)
    origin = osim.Vec3(0)
    platform_pin = osim.PinJoint("platform_pin", model.getGround(), origin, origin, platform, origin, origin)
    ankle = osim.PinJoint("ankle", platform, origin, origin, body, origin, origin)
    model.addJoint(platform_pin)
    model.addJoint(ankle)
    platform_angle = platform_pin.updCoordinate()
    platform_angle.setName("platform_angle")
    platform_angle.setPrescribedFunction(
        osim.Sine(p["platform.amplitude"], p["platform.angular_frequency"], p["platform.phase"], 0.0)
    )
    platform_angle.setDefaultIsPrescribed(True)
    ankle_angle = ankle.updCoordinate()
    ankle_angle.setName("ankle_angle")
    ankle_angle.setRangeMin(-math.pi)
    ankle_angle.setRangeMax(math.pi)
    stop = osim.ExpressionBasedCoordinateForce("ankle_angle", stop_expression(p))
    stop.setName("ankle_stop")
    model.addForce(stop)
    controller = osim.PrescribedController()
    controller.setName("tensions")
    for muscle in MUSCLES:
        s = _side_sign(p, muscle)
        arm, height = p[f"{muscle}.moment_arm"], p[f"{muscle}.attachment_height"]
        actuator = osim.PathActuator()
        actuator.setName(muscle)
        actuator.setOptimalForce(1.0)  # the control is the tension in newtons
        actuator.setMinControl(-math.inf)
        actuator.setMaxControl(math.inf)
        # the foot point s·arm anterior of the ankle at its height, the shank point above it at height
        actuator.addNewPathPoint(f"{muscle}_foot", platform, osim.Vec3(-s * arm, 0, 0))
        actuator.addNewPathPoint(f"{muscle}_shank", body, osim.Vec3(-s * arm, height, 0))
        model.addForce(actuator)
        controller.addActuator(actuator)
        controller.prescribeControlForActuator(muscle, _spline(tension_time, tensions[muscle]))
    model.addController(controller)
    model.finalizeConnections()
    return model


def run_opensim(model, p: Plant, times: np.ndarray, accuracy: float) -> dict[str, np.ndarray]:
    """Integrate the OpenSim model from the FMU's initial state, stopping at every output time."""
    import opensim as osim

    state = model.initSystem()
    coordinates = model.getCoordinateSet()
    platform, ankle = coordinates.get("platform_angle"), coordinates.get("ankle_angle")
    # the body's initial angle and rate are the FMU's states; the ankle is the body relative to the platform
    ankle.setValue(state, p["body.angle"] - platform.getValue(state))
    ankle.setSpeedValue(state, p["body.angular_velocity"] - platform.getSpeedValue(state))
    paths = {m: osim.PathActuator.safeDownCast(model.getForceSet().get(m)) for m in MUSCLES}
    manager = osim.Manager(model)
    manager.setIntegratorMethod(osim.Manager.IntegratorMethod_RungeKuttaMerson)
    manager.setIntegratorAccuracy(accuracy)
    manager.initialize(state)
    out = {n: np.empty_like(times) for n in ("platform_angle", "ankle_angle", "length_cw", "length_ccw")}

    def record(k: int, s) -> None:
        model.realizeVelocity(s)
        out["platform_angle"][k], out["ankle_angle"][k] = platform.getValue(s), ankle.getValue(s)
        for muscle in MUSCLES:
            out[f"length_{muscle.split('_')[1]}"][k] = paths[muscle].getLength(s)

    record(0, state)
    for k in range(1, len(times)):
        record(k, manager.integrate(float(times[k])))
    out["body_angle"] = out["platform_angle"] + out["ankle_angle"]
    return out


def _simulate(p: Plant, tension_time, tensions, times, accuracy) -> dict[str, np.ndarray]:
    return run_opensim(build_model(p, tension_time, tensions), p, times, accuracy)


def simulate_in_opensim(
    p: Plant, tension_time: np.ndarray, tensions: dict[str, np.ndarray], times: np.ndarray, accuracy: float
) -> dict[str, np.ndarray]:
    """Build and run the OpenSim model in a child process. OpenSim's wheel carries its own CasADi (for
    Moco), whose symbols its libraries cannot find once the casadi that the FMU builder uses (through
    pymoca) is loaded: the import then fails, so OpenSim never shares a process with the builder."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_simulate, p, tension_time, tensions, times, accuracy).result()


def muscle_tension(
    p: Plant,
    muscle: str,
    length_times: np.ndarray,
    length: np.ndarray,
    times: np.ndarray,
    voltage: np.ndarray,
) -> np.ndarray:
    """The linear-Hill tension (PartialLinearHillMuscle.mo) on the grid ``times`` along a length history
    (a cubic spline through ``length`` at ``length_times``), each voltage held over its step of ``times``.
    The internal tension's ODE is linear with a constant rate c = (k_se + k_pe)/b:
    T' = r(t) − c·T, r = k_se/b·(k_pe·x + b·ẋ + A), so each step is the exact convolution
    T₁ = e^{−ch}·T₀ + ∫₀ʰ e^{−c(h−τ)} r dτ, whose b·ẋ part integrates by parts into the lengths at the
    step's ends; the rest is 8-point Gauss–Legendre quadrature."""
    from scipy.interpolate import CubicSpline

    k_se, k_pe, b = (p[f"{muscle}.{n}"] for n in ("serial_stiffness", "parallel_stiffness", "damping"))
    f_max, v_o, steep, offset = (
        p[f"{muscle}.{n}"] for n in ("max_force", "half_activation_voltage", "steepness", "force_offset")
    )
    rest, width, t_max = p[f"{muscle}.rest_length"], p[f"{muscle}.width"], p[f"{muscle}.max_tension"]
    rate = (k_se + k_pe) / b
    spline = CubicSpline(length_times, length)
    nodes, weights = np.polynomial.legendre.leggauss(8)
    h = np.diff(times)[:, None]
    tau = 0.5 * h * (nodes + 1)
    x = spline(times[:-1, None] + tau) - rest
    stimulus = np.maximum(0.0, f_max / (1 + np.exp(steep * (v_o - voltage[:-1]))) + offset)
    active = np.maximum(0.0, 1 - (x / width) ** 2) * stimulus[:, None]
    # ∫ e^{−c(h−τ)} (k_pe·x + A) dτ, and ∫ e^{−c(h−τ)} b·ẋ dτ = b·(x(h) − e^{−ch}·x(0) − c·∫ e^{−c(h−τ)} x dτ)
    decay = np.exp(-rate * h[:, 0])
    smooth = 0.5 * h[:, 0] * ((np.exp(-rate * (h - tau)) * (k_pe * x + active - b * rate * x)) @ weights)
    ends = spline(times) - rest
    driven = k_se / b * (smooth + b * (ends[1:] - decay * ends[:-1]))
    internal = np.empty_like(times)
    internal[0] = p[f"{muscle}.internal_tension"]
    for k in range(len(times) - 1):
        internal[k + 1] = decay[k] * internal[k] + driven[k]
    return np.clip(internal, 0.0, t_max)


def compare_case(
    fmu: Path,
    case: Case,
    stop_time: float | None = None,
    tolerance: float = FMU_TOLERANCE,
    accuracy: float = OPENSIM_ACCURACY,
    plant_changes: dict[str, float] | None = None,
) -> dict:
    """Run one case in both engines; the agreement of the body angle (degrees), of the muscle lengths and
    of the tension the muscle law gives along OpenSim's motion. ``plant_changes`` alters the OpenSim
    model's values only (for showing that the comparison sees a difference)."""  # fmt: skip
    stop_time = check_duration(case.stop_time if stop_time is None else stop_time)
    started = time.perf_counter()
    ref = run_fmu(fmu, case, stop_time, tolerance)
    fmu_seconds = time.perf_counter() - started
    p = plant_values(fmu, case, ref)
    if plant_changes:
        unknown = sorted(set(plant_changes) - set(p.values))
        if unknown:
            raise KeyError(f"plant_changes names {unknown}, which are not the FMU's variables")
        p = Plant(p.values | plant_changes)
    tensions = {m: ref[f"tension_{m.split('_')[1]}"] for m in MUSCLES}
    started = time.perf_counter()
    every = round(COMPARE_STEP / case.fmu_step)
    compared = {n: v[::every] for n, v in ref.items()}
    times = compared["time"]
    sim = simulate_in_opensim(p, ref["time"], tensions, times, accuracy)
    opensim_seconds = time.perf_counter() - started
    angle_error = np.abs(sim["body_angle"] - compared["body_angle"])
    worst = int(np.argmax(angle_error))
    result = {
        "case": case.name,
        "description": case.description,
        "stop_time_s": stop_time,
        "fmu_tolerance": tolerance,
        "fmu_step_s": case.fmu_step,
        "opensim_accuracy": accuracy,
        "max_abs_body_angle_difference_deg": math.degrees(float(angle_error[worst])),
        "at_time_s": float(times[worst]),
        "body_angle_range_deg": [
            math.degrees(float(np.min(ref["body_angle"]))),
            math.degrees(float(np.max(ref["body_angle"]))),
        ],  # fmt: skip
        "max_abs_platform_angle_difference_deg": math.degrees(
            float(np.max(np.abs(sim["platform_angle"] - compared["platform_angle"])))
        ),
        "length_residual_m": {},
        "tension_residual_N": {},
        "max_tension_N": {},
        "fmu_seconds": fmu_seconds,
        "opensim_seconds": opensim_seconds,
    }
    for muscle in MUSCLES:
        key = muscle.split("_")[1]
        length = sim[f"length_{key}"]
        result["length_residual_m"][muscle] = float(np.max(np.abs(length - compared[f"length_{key}"])))
        law = muscle_tension(p, muscle, times, length, ref["time"], ref[f"motor_v_{key}"])
        result["tension_residual_N"][muscle] = float(np.max(np.abs(law - ref[f"tension_{key}"])))
        result["max_tension_N"][muscle] = float(np.max(ref[f"tension_{key}"]))
    return result


def _markdown(results: list[dict]) -> str:
    lines = [
        "# The plant in OpenSim against the FMU",
        "",
        "OpenSim builds the block person (pin joints, prescribed platform, the FMU's stop law as an "
        "ExpressionBasedCoordinateForce, the muscles as path actuators whose tension is the FMU's) and "
        "integrates it with Runge-Kutta-Merson; the FMU co-simulates with its own integrator "
        "(`python -m fmu crosscheck-opensim`, fmu/opensim_crosscheck.py).",
        "",
        "| case | duration | body angle range | max abs body-angle difference | muscle lengths | "
        "muscle law along OpenSim's motion (cw, ccw) |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        lo, hi = r["body_angle_range_deg"]
        lines.append(
            f"| {r['case']} | {r['stop_time_s']:g} s | {lo:.3f}° … {hi:.3f}° | "
            f"{r['max_abs_body_angle_difference_deg']:.2e}° (at {r['at_time_s']:.3f} s) | "
            f"{max(r['length_residual_m'].values()):.1e} m | "
            + ", ".join(f"{v:.1e} N" for v in r["tension_residual_N"].values())
            + " |"
        )
    lines += ["", "Cases:", ""] + [f"- `{r['case']}`: {r['description']}" for r in results]
    r = results[0]
    lines += [
        "",
        f"FMU tolerance {r['fmu_tolerance']:g}, OpenSim accuracy {r['opensim_accuracy']:g}, "
        "FMU communication steps: "
        + ", ".join(f"{r['case']} {r['fmu_step_s'] * 1e3:g} ms" for r in results)
        + f"; compared every {COMPARE_STEP * 1e3:g} ms.",
        "",
    ]
    return "\n".join(lines)


def main(fmu: Path, out: Path, cases: list[str], stop_time: float | None) -> list[dict]:
    """Run the cases and write RESULT_JSON and RESULT_MD into the folder ``out``."""
    results = []
    for name in cases:
        result = compare_case(fmu, CASES[name], stop_time)
        results.append(result)
        print(
            f"{name}: max |Δ body angle| {result['max_abs_body_angle_difference_deg']:.2e}° over "
            f"{result['stop_time_s']:g} s (FMU {result['fmu_seconds']:.1f} s, "
            f"OpenSim {result['opensim_seconds']:.1f} s)"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / RESULT_JSON).write_text(json.dumps({"cases": results}, indent=2, ensure_ascii=False) + "\n")
    (out / RESULT_MD).write_text(_markdown(results))
    return results
