"""The closed loop as an SSP 1.0 package: the plant FMU, the SNS controller FMU, their connections and the
parameter sets of the study's designs, so that any SSP tool runs the same study.

Archive layout::

    SystemStructure.ssd        the system with the first design's controller parameters (the FSA design)
    <design>.ssd               the same system with another design's parameters (an SSP variant), one each
    resources/BlockPerson.fmu  the plant
    resources/SNSController.fmu  the controller, built for the experiment and its reading
    resources/plant.ssv        the plant's parameters: platform, initial lean, the reading's plant values
    resources/<design>.ssv     the controller's free parameters and SNS step, one per design

The components are "plant" and "controller"; every connection joins variables of the same name and unit
(the signal table, pipeline/study/signals.py). The communication step and the FMU tolerance, which SSP 1.0
cannot state, are in annotations of the system (docs/ssp.md): first OMSimulator's own (type
OMS_ANNOTATION_TYPE: its fixed-step master, which is how OMSimulator learns the system's type), then ours
(type ANNOTATION_TYPE). Nothing is annotated at the SSD's root, which OMSimulator refuses.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmu.runtime import LoadedFmu
from fmu.units import parse_unit
from pipeline.cosim.controller_fmu import IDENTIFIER as CONTROLLER_IDENTIFIER
from pipeline.cosim.controller_fmu import SNS_STEP, build_controller_fmu
from pipeline.study.readings import PLANT_PARAMETERS
from pipeline.study.signals import RECORDED, SNS_TO_PLANT, plant_to_sns

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    # OMSimulator's vendor namespace (the URI its own exports declare; it matches the "oms:" prefix by name)
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

PLANT, CONTROLLER = "plant", "controller"
PLANT_SET = "plant"
FIRST_DESIGN = "FSA"
#: the annotation that carries what SSP 1.0 has no element for
ANNOTATION_TYPE = "balance-fmu.cosimulation"
#: OMSimulator's vendor annotation: it reads a system's type (and its master's step) only from the first
#: ssc:Annotation inside ssd:System's ssd:Annotations, and only when that one has this type
OMS_ANNOTATION_TYPE = "org.openmodelica"
#: the default experiment's note on the tolerance (docs/ssp.md, "Tolerance")
TOLERANCE_NOTE = (
    "run the plant at this relative tolerance (fmi2SetupExperiment / fmi3EnterInitializationMode): the "
    "study's results are at it, and a tool's own default changes them (1e-4 puts the body angle about "
    "2e-4 deg off at 60 s)"
)
FMU_MIME = "application/x-fmu-sharedlibrary"
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


@dataclass(frozen=True)
class Design:
    """A named set of the controller's free parameters."""

    name: str
    parameters: dict[str, float]
    source: str  # where the values come from (a params file, or the design's own)


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    unit: str | None
    integer: bool = False


def _units_element(parent: ET.Element, prefix: str, units: set[str]) -> None:
    if not units:
        return
    element = ET.SubElement(parent, _q(prefix, "Units"))
    for unit in sorted(units):
        factor, exponents = parse_unit(unit)
        u = ET.SubElement(element, _q("ssc", "Unit"), {"name": unit})
        base = {k: str(exponents[k]) for k in BASE_UNITS if k in exponents}
        if factor != 1.0:
            base["factor"] = repr(factor)
        ET.SubElement(u, _q("ssc", "BaseUnit"), base)


def _xml(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def parameter_set_xml(name: str, parameters: list[Parameter], description: str) -> bytes:
    """An SSV parameter set (SSP 1.0) with the units it uses."""
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name, "description": description})
    values = ET.SubElement(root, _q("ssv", "Parameters"))
    for p in parameters:
        element = ET.SubElement(values, _q("ssv", "Parameter"), {"name": p.name})
        if p.integer:
            ET.SubElement(element, _q("ssv", "Integer"), {"value": str(int(p.value))})
        else:
            attributes = {"value": repr(float(p.value))}
            if p.unit:
                attributes["unit"] = p.unit
            ET.SubElement(element, _q("ssv", "Real"), attributes)
    _units_element(root, "ssv", {p.unit for p in parameters if p.unit and not p.integer})
    return _xml(root)


@dataclass(frozen=True)
class Connector:
    name: str
    kind: str  # input, output
    unit: str


def _connectors(fmu: LoadedFmu, names: list[str]) -> list[Connector]:
    return [Connector(n, fmu.variables[n].causality, fmu.variables[n].unit or "") for n in names]


def system_description_xml(
    name: str,
    description: str,
    components: dict[str, tuple[str, list[Connector], str]],
    connections: list[tuple[str, str, str, str]],
    stop_time: float,
    annotation: dict[str, str],
    step_size: float,
    tolerance: float,
) -> bytes:
    """SystemStructure.ssd: components {name: (FMU path in the archive, connectors, parameter-set path)}
    and connections (start element, start connector, end element, end connector).

    The system's ssd:Annotations (the last child of ssd:System, as SSP 1.0 orders it) hold OMSimulator's
    annotation first (a fixed-step master of `step_size` and `tolerance`: OMSimulator 3.0 reads only the
    first annotation for the system's type) and the project's `annotation` after it."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name, "description": description})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    units: set[str] = set()
    for component, (source, connectors, parameter_set) in components.items():
        element = ET.SubElement(
            elements, _q("ssd", "Component"), {"name": component, "type": FMU_MIME, "source": source}
        )
        listed = ET.SubElement(element, _q("ssd", "Connectors"))
        for c in connectors:
            connector = ET.SubElement(listed, _q("ssd", "Connector"), {"name": c.name, "kind": c.kind})
            ET.SubElement(connector, _q("ssc", "Real"), {"unit": c.unit} if c.unit else {})
            if c.unit:
                units.add(c.unit)
        bindings = ET.SubElement(element, _q("ssd", "ParameterBindings"))
        ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"source": parameter_set})
    joined = ET.SubElement(system, _q("ssd", "Connections"))
    for start_element, start_connector, end_element, end_connector in connections:
        ET.SubElement(
            joined,
            _q("ssd", "Connection"),
            {
                "startElement": start_element,
                "startConnector": start_connector,
                "endElement": end_element,
                "endConnector": end_connector,
            },
        )
    annotations = ET.SubElement(system, _q("ssd", "Annotations"))
    oms = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": OMS_ANNOTATION_TYPE})
    information = ET.SubElement(
        ET.SubElement(oms, _q("oms", "Annotations")), _q("oms", "SimulationInformation")
    )
    ET.SubElement(
        information,
        _q("oms", "FixedStepMaster"),
        {
            "description": "oms-ma",
            "stepSize": repr(step_size),
            "absoluteTolerance": repr(tolerance),
            "relativeTolerance": repr(tolerance),
        },
    )
    note = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": ANNOTATION_TYPE})
    ET.SubElement(note, "CoSimulation", annotation)
    _units_element(root, "ssd", units)
    experiment = ET.SubElement(
        root, _q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": repr(stop_time)}
    )
    # SSP 1.0's default experiment has no tolerance: a note says which one the results need
    notes = ET.SubElement(ET.SubElement(experiment, _q("ssd", "Annotations")), _q("ssc", "Annotation"))
    notes.set("type", ANNOTATION_TYPE)
    ET.SubElement(
        notes,
        "Tolerance",
        {
            "relative": repr(tolerance),
            "component": PLANT,
            "note": TOLERANCE_NOTE,
        },
    )
    return _xml(root)


def plant_parameters(experiment, plant: LoadedFmu) -> list[Parameter]:
    """The plant's parameters of the experiment: the platform, the initial lean and the reading's plant
    values (the FMU's own value where the reading leaves one open), each with its unit."""
    from pipeline.cosim.master import experiment_start_values

    values = experiment_start_values(experiment)
    for names in PLANT_PARAMETERS.values():
        for n in names:
            values.setdefault(n, plant.start_value(n))
    return [Parameter(n, float(v), plant.variables[n].unit) for n, v in values.items()]


def controller_parameters(design: Design, controller: LoadedFmu, sns_step_ms: float) -> list[Parameter]:
    values = {**design.parameters, SNS_STEP: sns_step_ms}
    unknown = sorted(set(values) - set(controller.vr))
    if unknown:
        raise ValueError(f"design {design.name!r} sets {unknown}, which the controller FMU does not have")
    return [Parameter(n, float(v), controller.variables[n].unit) for n, v in values.items()]


def variant_file(design: str) -> str:
    """The SSD of a design: the default SystemStructure.ssd for the first, a variant for the others."""
    return "SystemStructure.ssd" if design == FIRST_DESIGN else f"{design}.ssd"


def export_ssp(
    experiment,
    plant_fmu: Path,
    designs: list[Design],
    out: Path,
    fmi_version: int = 2,
    plant_fmu_for_version: Path | None = None,
) -> dict:
    """Write the SSP archive `out` for `experiment`; designs[0] is the default (FSA). Returns a summary.

    plant_fmu: the FMI 2.0 plant the controller is built against; plant_fmu_for_version: the plant FMU that
    goes into the archive when fmi_version is 3 (the FMI 3.0 build of the same plant)."""
    if not designs or designs[0].name != FIRST_DESIGN:
        raise ValueError(f"the first design must be {FIRST_DESIGN!r}")
    names = [d.name for d in designs]
    if len(set(names)) != len(names):
        raise ValueError(f"design names must be unique, got {names}")
    for d in names:
        if not d.replace("_", "").isalnum():
            raise ValueError(f"design name {d!r} must be letters, digits and underscores (it names files)")
    packaged_plant = Path(plant_fmu if fmi_version == 2 else plant_fmu_for_version or "")
    if not packaged_plant.is_file():
        raise ValueError(f"the FMI {fmi_version}.0 plant FMU {packaged_plant} does not exist")
    sim = experiment.simulation
    with tempfile.TemporaryDirectory(prefix="ssp-") as tmp:
        root = Path(tmp)
        resources = root / "resources"
        built = build_controller_fmu(
            experiment, resources, plant_fmu, free=None, params_file=None, fmi_version=fmi_version
        )
        plant_name = packaged_plant.name
        shutil.copyfile(packaged_plant, resources / plant_name)
        sensed = plant_to_sns(experiment.balance_design())
        with LoadedFmu(resources / plant_name) as plant, LoadedFmu(built.path) as controller:
            plant_connectors = _connectors(
                plant,  # a plant output the SNS senses and the master records is one connector
                list(dict.fromkeys(s.fmu_variable for s in (*SNS_TO_PLANT, *sensed, *RECORDED))),
            )
            controller_connectors = _connectors(
                controller, [s.fmu_variable for s in sensed] + [s.fmu_variable for s in SNS_TO_PLANT]
            )
            for c in controller_connectors:
                peer = plant.variables[c.name]
                if (peer.unit or "") != c.unit:
                    raise ValueError(
                        f"{c.name}: the plant's unit {peer.unit!r} differs from the controller's"
                    )
            (resources / f"{PLANT_SET}.ssv").write_bytes(
                parameter_set_xml(
                    PLANT_SET,
                    plant_parameters(experiment, plant),
                    f"platform, initial lean and plant values of experiment {experiment.name!r} (reading "
                    f"{experiment.reading!r})",
                )
            )
            for design in designs:
                (resources / f"{design.name}.ssv").write_bytes(
                    parameter_set_xml(
                        design.name,
                        controller_parameters(design, controller, sim.sns_step_ms),
                        f"controller parameters of the {design.name} design ({design.source})",
                    )
                )
        connections = [(PLANT, s.fmu_variable, CONTROLLER, s.fmu_variable) for s in sensed] + [
            (CONTROLLER, s.fmu_variable, PLANT, s.fmu_variable) for s in SNS_TO_PLANT
        ]
        annotation = {
            "communicationStepSize": repr(sim.communication_step_s),
            "snsStepMs": repr(sim.sns_step_ms),
            "plantTolerance": repr(sim.fmu_tolerance),
            "scheme": "Jacobi: both FMUs step from the values exchanged at the start of the step",
            "experiment": experiment.name,
            "reading": experiment.reading,
        }
        for design in designs:
            components = {
                PLANT: (f"resources/{plant_name}", plant_connectors, f"resources/{PLANT_SET}.ssv"),
                CONTROLLER: (
                    f"resources/{CONTROLLER_IDENTIFIER}.fmu",
                    controller_connectors,
                    f"resources/{design.name}.ssv",
                ),
            }
            (root / variant_file(design.name)).write_bytes(
                system_description_xml(
                    "BalanceStudy",
                    f"McNeal & Hunt's balance study, {design.name} design: the block person on the "
                    f"oscillating platform (plant) balanced by the SNS (controller), experiment "
                    f"{experiment.name!r}",
                    components,
                    connections,
                    experiment.duration_s,
                    annotation,
                    sim.communication_step_s,
                    sim.fmu_tolerance,
                )
            )
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_suffix(out.suffix + ".tmp")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(root).as_posix())
        partial.replace(out)
    return {
        "ssp": str(out),
        "designs": {d.name: {"ssd": variant_file(d.name), "source": d.source} for d in designs},
        "fmi_version": fmi_version,
        "controller_guid": built.guid,
        "experiment": experiment.name,
        "reading": experiment.reading,
        "communication_step_s": sim.communication_step_s,
    }


def read_params_design(spec: str, network_spec) -> Design:
    """A design from `NAME=PATH` or `PATH` (a best_params.json; without NAME, the cost of the optimization
    that wrote it names it: PSO_study, PSO_coactivation)."""
    from pipeline.study.params import load_params

    name, _, path = spec.rpartition("=")
    path = Path(path)
    if not name:
        result = path.with_name("result.json")
        try:
            cost = json.loads(result.read_text())["profile"]["cost"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ValueError(
                f"--params {spec}: no {result} names the optimization's cost; give a name, NAME={spec}"
            ) from None
        name = f"PSO_{cost}"
    vector = load_params(path, network_spec)
    values = dict(zip(network_spec.free_parameter_names(), map(float, vector), strict=True))
    if not all(math.isfinite(v) for v in values.values()):
        raise ValueError(f"{path}: non-finite parameters")
    return Design(name, values, str(path))
