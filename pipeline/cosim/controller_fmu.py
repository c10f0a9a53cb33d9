"""The SNS controller as an FMU (FMI 2.0 or 3.0 co-simulation) on the same version-neutral core as the plants.

The network is the experiment's: its reading of the study's open choices and its [design] and [plant]
overrides fix the wiring, the mapping gains and (through the plant's T_max) the tension gain; they are built
into the FMU and recorded in resources/build-info.json. Its free parameters (the study's 3 tonic currents
and 7 synapse groups' E_s and g_max) stay FMU parameters, starting at the params file's values or the
design's own.

Every equation comes from the network's Python code through CasADi, as the compiled path's communication
step does (pipeline/cosim/compiled.py): the plant-to-SNS signal map (pipeline.study.signals.InputMap, the
loop's input_map), the network's `casadi_step` (exponential Euler) for the sub-steps and its
`casadi_steady_voltage` for the initial steady state. fmu/c/sns_model.c runs them: a communication step of
h that is a whole multiple of sns_step is h / sns_step sub-steps with the inputs held, as the Python master
steps the network; any other step ends with one partial sub-step of the remainder (docs/ssp.md).

The build is reproducible: resources/build-info.json, which feeds the GUID, records no absolute path (the
experiment file and the params file by a portable name and the SHA-256 of their content, `portable_file`),
so the same sources built in another folder give the same GUID, binary and archive. The FMU is built
on fmu's version-neutral core (fmu.build.write_fmu), as the plants are.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from fmu.build import (
    UNITY_FILE,
    ModelSources,
    c_sources_digest,
    guid_of,
    model_info_header,
    tool_name,
    write_fmu,
)
from fmu.description import model_description_xml
from fmu.freshness import source_digest
from fmu.layout import c_double, variable_layout
from fmu.modelica import Experiment as DefaultExperiment
from fmu.modelica import VariableInfo

# the free parameters' [min, max] in the model description are their physiological ranges, by name
from pipeline.study.balance import FREE_PARAMETER_RANGES

IDENTIFIER = "SNSController"
SNS_MODEL_SOURCES = ("sns_model.c",)
#: the parameter that sets the SNS sub-step; the free parameters come first
SNS_STEP = "sns_step"
#: the voltage of each neuron is the local variable "<neuron>.V"
VOLTAGE_SUFFIX = ".V"

FIELD_MEANINGS = {
    "I_tonic": "tonic stimulus current",
    "E_s": "synaptic reversal potential (absolute)",
    "g_max": "maximum synaptic conductance",
}
#: the SNS sub-step's range, ms: positive, at most the longest communication step an experiment allows
SNS_STEP_RANGE = (1e-6, 100.0)


@dataclass
class ControllerModel:
    """The controller's variables for the value-reference layout (layout.LayoutSource)."""

    variables: dict[str, VariableInfo]
    discrete_states: list[str]
    discrete_start: list[float]
    inputs: list[str]
    input_start: list[float]
    parameters: list[str]
    parameter_values: list[float]
    outputs: list[str]
    states: tuple = ()
    state_start: tuple = ()
    state_nominal: tuple = ()
    #: initialization computes the network's steady state, starting from the voltages' start values
    discrete_initial: str = "approx"
    calculated_parameters: tuple = ()
    algebraic_variability: str = "discrete"
    parameter_types: list[str] = field(default_factory=list)

    def __post_init__(self):
        self.parameter_types = ["Real"] * len(self.parameters)

    @property
    def algebraics(self) -> list[str]:
        return self.outputs


@dataclass
class ControllerHeader:
    """What modelDescription.xml says of the controller as a whole (description.ModelHeader)."""

    class_name: str
    description: str
    identifier: str
    experiment: DefaultExperiment


@dataclass
class BuiltController:
    path: Path
    guid: str
    fmi_version: int
    record: dict


def _free_parameter_info(spec) -> dict[str, VariableInfo]:
    groups = {g.name: g for g in spec.groups}
    info = {}
    for p in spec.free_parameters():
        group = p.name.split(".", 1)[0]
        low, high = FREE_PARAMETER_RANGES[p.name]
        info[p.name] = VariableInfo(
            p.name,
            f"{FIELD_MEANINGS[p.field]} of {group}: {groups[group].description}",
            unit=p.unit,
            minimum=low,
            maximum=high,
        )
    return info


def controller_model(loop, free: np.ndarray, initial_inputs: np.ndarray) -> ControllerModel:
    """The variables of the controller of a ClosedLoop (its network and design), with the free-parameter
    values `free` and the inputs' start values `initial_inputs` (the plant's outputs at t = 0)."""
    from pipeline.study.signals import SNS_TO_PLANT, plant_to_sns

    net, sim = loop.network, loop.experiment.simulation
    sensed = plant_to_sns(loop.design)
    spec = net.spec
    info = _free_parameter_info(spec)
    for p, value in zip(spec.free_parameters(), free, strict=True):
        low, high = FREE_PARAMETER_RANGES[p.name]
        if not low <= value <= high:
            raise ValueError(
                f"free parameter {p.name} = {float(value)!r} {p.unit} lies outside the controller FMU's "
                f"range [{low}, {high}]"
            )
    info[SNS_STEP] = VariableInfo(
        SNS_STEP,
        "step of the network's integrator (exponential Euler); a communication step that is not a whole "
        "multiple of it ends with a partial step of the remainder",
        unit="ms",
        minimum=SNS_STEP_RANGE[0],
        maximum=SNS_STEP_RANGE[1],
    )
    neurons = list(spec.neurons)
    halves = spec.metadata.get("halves", {})
    for n in neurons:
        where = f" ({halves[n.name]} half)" if halves.get(n.name) in ("ccw", "cw") else ""
        info[n.name + VOLTAGE_SUFFIX] = VariableInfo(
            n.name + VOLTAGE_SUFFIX, f"membrane voltage of neuron {n.name}{where}", unit="mV"
        )
    for s in SNS_TO_PLANT:  # the outputs carry the network's outputs to the plant's inputs of the same name
        neuron = spec.outputs[s.sns_side]
        info[s.fmu_variable] = VariableInfo(
            s.fmu_variable,
            f"voltage of the motor neuron {neuron}, drives the plant's {s.fmu_variable} (mV)",
            unit=s.unit,
        )
    for s in sensed:
        unit_info = {"unit": s.unit}
        if s.unit == "rad":
            unit_info |= {"display_unit": "deg", "quantity": "Angle"}
        info[s.fmu_variable] = VariableInfo(
            s.fmu_variable,
            f"the plant's {s.fmu_variable}, read by neuron {s.sns_side}: {s.conversion}",
            **unit_info,
        )
    return ControllerModel(
        variables=info,
        discrete_states=[n.name + VOLTAGE_SUFFIX for n in neurons],
        discrete_start=[n.E_r for n in neurons],
        inputs=[s.fmu_variable for s in sensed],
        input_start=[float(v) for v in initial_inputs],
        parameters=[*spec.free_parameter_names(), SNS_STEP],
        parameter_values=[*map(float, free), sim.sns_step_ms],
        outputs=[s.fmu_variable for s in SNS_TO_PLANT],
    )


def controller_functions(loop) -> list[ca.Function]:
    """The CasADi functions sns_model.c calls, from the network's own equations and the signal map."""
    from pipeline.study.signals import PLANT_OUTPUTS, plant_to_sns

    a, b = loop.input_map.A, loop.input_map.b
    read = [PLANT_OUTPUTS.index(s.fmu_variable) for s in plant_to_sns(loop.design)]
    unread = [j for j in range(len(PLANT_OUTPUTS)) if j not in read]
    if np.any(a[:, unread]):
        raise ValueError(
            f"the SNS reads plant outputs {[PLANT_OUTPUTS[j] for j in unread]} that the controller FMU "
            "has no input for"
        )
    u = ca.SX.sym("u", len(read))
    currents = ca.mtimes(ca.DM(a[:, read]), u) + ca.DM(b)
    return [
        ca.Function("sns_input_currents", [u], [currents], ["u"], ["I_app"]),
        loop.network.casadi_step(),
        loop.network.casadi_steady_voltage(),
    ]


def initial_dependencies(loop, model: ControllerModel, layout, functions) -> dict[int, list[int]]:
    """The Knowns of Initialization Mode each output depends on there (by value reference). At the end of
    initialization the voltages are the fixed point V = V_inf(V, I(u), p) (sns_model.c), so an output, the
    voltage of a motor neuron, depends on the inputs and parameters that reach that neuron's V_inf directly
    or through the voltages it depends on: the closure of V_inf's sparsity in V, applied to its sparsity in
    u and p. The voltages' start values (initial="approx") are no Knowns: the iteration merely starts
    there."""
    from pipeline.study.signals import SNS_TO_PLANT

    currents_of, _, steady = functions
    n, n_u = len(model.discrete_states), len(model.inputs)
    V, u = ca.SX.sym("V", n), ca.SX.sym("u", n_u)
    p = ca.SX.sym("p", steady.size1_in(2))
    v_inf = steady(V, currents_of(u), p)

    def pattern(wrt):
        return np.array(ca.DM(ca.jacobian(v_inf, wrt).sparsity(), 1)) != 0

    through = pattern(V)
    reach = np.eye(n, dtype=bool)  # reach[i, j]: V_i depends on V_j through the iteration
    while True:
        grown = reach | ((reach.astype(int) @ through.astype(int)) > 0)
        if (grown == reach).all():
            break
        reach = grown
    on_u = (reach.astype(int) @ pattern(u).astype(int)) > 0
    on_p = (reach.astype(int) @ pattern(p).astype(int)) > 0
    vr = {(v.kind, v.index): v.vr for v in layout}
    output_neurons = [loop.network.index(loop.network.spec.outputs[s.sns_side]) for s in SNS_TO_PLANT]
    deps = {}
    for j, neuron in enumerate(output_neurons):
        knowns = [vr[("input", i)] for i in np.flatnonzero(on_u[neuron])]
        knowns += [vr[("parameter", k)] for k in np.flatnonzero(on_p[neuron])]
        deps[vr[("algebraic", j)]] = sorted(knowns)
    return deps


def controller_info(loop, model: ControllerModel) -> str:
    """The controller's own definitions in model_info.h (sns_model.c reads them)."""
    from pipeline.sns.network import STEADY_STATE_TOL_MV
    from pipeline.study.signals import SNS_TO_PLANT

    net = loop.network
    output_neurons = [net.index(net.spec.outputs[s.sns_side]) for s in SNS_TO_PLANT]
    assert [s.fmu_variable for s in SNS_TO_PLANT] == model.outputs
    return (
        f"#define N_CURRENTS {net.n_inputs}\n"
        f"#define SNS_STEP_PARAMETER {model.parameters.index(SNS_STEP)}\n"
        f"#define STEADY_STATE_TOL_MV {c_double(STEADY_STATE_TOL_MV)}\n"
        f"#define STEADY_STATE_MAX_ITER {net.steady_state_max_iter}\n"
        f"static const int OUTPUT_NEURON[{len(output_neurons)}] = "
        f"{{{', '.join(map(str, output_neurons))}}};\n"
    )


def portable_file(path: str | Path | None) -> dict | str | None:
    """A file the build read, recorded without its folder (which would make the build depend on where the
    checkout or the user's file lies): a built-in file of the installed packages by its path inside them
    (pipeline/study/experiments/fsa.toml), any other by its name, each with the SHA-256 of its content. A
    source that is no file (such as "<defaults>") is kept as it is."""
    if path is None:
        return None
    file = Path(path)
    if not file.is_file():
        if file.is_absolute():
            raise ValueError(f"the build reads {file}, which is not a file")
        return str(path)
    packages = Path(__file__).resolve().parents[2]  # the folder holding the pipeline package
    resolved = file.resolve()
    name = (
        resolved.relative_to(packages).as_posix()
        if resolved.is_relative_to(packages / "pipeline")
        else file.name
    )
    return {"file": name, "sha256": hashlib.sha256(resolved.read_bytes()).hexdigest()}


def build_record(loop, experiment, free, params_file, plant_fmu) -> dict:
    """What the controller was built for: resources/build-info.json (also hashed into the GUID). No absolute
    path: the experiment's and the params file's are recorded by `portable_file`."""
    from pipeline.study.readings import get_reading

    spec = loop.network.spec
    return {
        "kind": "sns_controller",
        "experiment": experiment.to_dict() | {"source": portable_file(experiment.source)},
        "reading": get_reading(experiment.reading).to_dict(),
        "design": loop.design.to_dict(),
        "free_parameters": dict(zip(spec.free_parameter_names(), map(float, free), strict=True)),
        "params_file": portable_file(params_file),
        "t_max_N": loop.t_max,
        "plant_constants": loop.plant_constants.__dict__,
        "plant_start_values": experiment.plant_start_values(),
        "plant_fmu_guid": loop.fmu.guid,
    }


def controller_documentation(record: dict, model: ControllerModel, fmi_version: int) -> str:
    """documentation/index.html: what the controller is, what it was built for, its variables."""
    rows = "".join(
        f"<tr><td><code>{name}</code></td><td>{v.unit or ''}</td><td>{v.description}</td></tr>"
        for name, v in model.variables.items()
    )
    experiment = record["experiment"]
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>{IDENTIFIER}</title></head><body><h1>{IDENTIFIER}</h1>"
        f"<p>FMI {fmi_version}.0 co-simulation FMU of McNeal &amp; Hunt's balance SNS (reconstruction), "
        f"built for experiment <code>{experiment['name']}</code> under reading "
        f"<code>{experiment['reading']}</code> (resources/build-info.json records the design, the reading "
        "and the plant values). Connect its inputs to the plant's outputs of the same names and its outputs "
        "to the plant's motor-voltage inputs. Each communication step h runs exponential-Euler sub-steps "
        "with the inputs held: when h is a whole multiple n of sns_step (within 1e-9 relative), n sub-steps "
        "of h / n; otherwise (such as a master's residual last step) floor(h / sns_step) sub-steps of "
        "sns_step and then one partial sub-step of the remainder, with the same integrator. A step too "
        "small to advance time in double precision (t + h == t) is a no-op that returns OK. "
        "Initialization puts the network at its steady state for the inputs given then.</p>"
        "<p>Parameter ranges, enforced (a value outside is refused, naming it): tonic currents "
        f"{_range('I_tonic')} nA, reversal potentials {_range('E_s')} mV, maximum conductances "
        f"{_range('g_max')} uS, sns_step [{SNS_STEP_RANGE[0]:g}, {SNS_STEP_RANGE[1]:g}] ms. The experiment "
        f"runs the plant at relative tolerance {experiment['simulation']['fmu_tolerance']:g}; a master "
        "that gives the plant its own default tolerance changes the closed loop's results.</p>"
        "<table border='1'><tr><th>name</th><th>unit</th><th>description</th></tr>"
        + rows
        + "</table></body></html>\n"
    )


def _range(field: str) -> str:
    """The range of the free parameters of a field (I_tonic, E_s, g_max), as "[low, high]"."""
    ranges = {FREE_PARAMETER_RANGES[n] for n in FREE_PARAMETER_RANGES if n.endswith("." + field)}
    if len(ranges) != 1:
        raise ValueError(f"the free parameters of field {field} have the ranges {sorted(ranges)}, not one")
    ((low, high),) = ranges
    return f"[{low:g}, {high:g}]"


def build_controller_fmu(
    experiment,
    out_dir: Path,
    plant_fmu: Path,
    free: np.ndarray | None = None,
    params_file: Path | None = None,
    fmi_version: int = 2,
) -> BuiltController:
    """Build <out_dir>/SNSController.fmu for `experiment` (a pipeline.study.experiment.Experiment).

    plant_fmu: the FMI 2.0 plant FMU the experiment runs on (its constants set the tension gain, its
    outputs at t = 0 the inputs' start values); free: the free-parameter vector (default: the design's).
    """
    from pipeline.cosim.master import ClosedLoop
    from pipeline.study.signals import PLANT_OUTPUTS, plant_to_sns

    with ClosedLoop(plant_fmu, experiment, 1) as loop:
        spec = loop.network.spec
        free = spec.free_parameter_defaults() if free is None else np.asarray(free, dtype=float)
        loop.network.parameters(free)  # refuses values that make the network meaningless, naming them
        y0 = loop.plant.start(loop.start_values(), experiment.simulation.fmu_tolerance)[0]
        initial_inputs = [y0[PLANT_OUTPUTS.index(s.fmu_variable)] for s in plant_to_sns(loop.design)]
        model = controller_model(loop, free, initial_inputs)
        functions = controller_functions(loop)
        extra = controller_info(loop, model)
        record = build_record(loop, experiment, free, params_file, plant_fmu)
    layout = variable_layout(model, with_time=fmi_version == 3)
    digest = hashlib.sha256(f"{IDENTIFIER} FMI {fmi_version}".encode())
    digest.update(json.dumps([v.__dict__ for v in layout], default=str).encode())
    digest.update(extra.encode())
    digest.update(json.dumps(record, default=str, sort_keys=True).encode())
    for f in functions:
        digest.update(f.serialize().encode())
    digest.update(c_sources_digest(SNS_MODEL_SOURCES, fmi_version))
    guid = guid_of(digest)
    sim = experiment.simulation
    header = ControllerHeader(
        IDENTIFIER,
        f"McNeal & Hunt's balance SNS (reconstruction, {loop.network.n_neurons} neurons) for experiment "
        f"{experiment.name!r}, reading {experiment.reading!r}; inputs: the plant's ankle angle and muscle "
        "tensions, outputs: the motor-neuron voltages (mV)",
        IDENTIFIER,
        DefaultExperiment(0.0, experiment.duration_s, interval=sim.communication_step_s),
    )
    dependencies = [[] for _ in model.outputs]  # the outputs are voltages: no direct feed-through
    xml = model_description_xml(
        header,
        guid,
        layout,
        dependencies,
        [UNITY_FILE],
        tool_name(),
        fmi_version,
        model_exchange=False,
        derivatives=False,
        initial_dependencies=initial_dependencies(loop, model, layout, functions),
    )
    info = model_info_header(model, IDENTIFIER, IDENTIFIER, guid, functions, layout, False, extra)
    record |= {
        "fmi_version": fmi_version,
        "guid": guid,
        "source_digest": source_digest(),
        "tool": tool_name(),
    }
    path = write_fmu(
        out_dir,
        IDENTIFIER,
        fmi_version,
        ModelSources(functions, info, SNS_MODEL_SOURCES),
        xml,
        record,
        controller_documentation(record, model, fmi_version),
    )
    return BuiltController(path, guid, fmi_version, record)
