"""modelDescription.xml (FMI 2.0 or 3.0, model exchange and co-simulation) from the value-reference layout."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Protocol

from fmu.layout import Variable
from fmu.modelica import Experiment
from fmu.units import DISPLAY_UNITS, parse_unit

LOG_CATEGORIES = {
    "logStatusError": "errors: bad calls, bad arguments, non-finite values",
    "logStatusDiscard": "co-simulation steps the integrator could not complete",
    "logCalls": "every FMI call (debug)",
}
#: the base type of a layout row in each FMI version
TYPE_ELEMENTS = {2: {"Real": "Real", "Integer": "Integer"}, 3: {"Real": "Float64", "Integer": "Int32"}}


def _number(value: float, integer: bool = False) -> str:
    return str(int(value)) if integer else repr(float(value))


class ModelHeader(Protocol):
    """What the description says of the model as a whole (fmu.modelica.FlatModel is one)."""

    class_name: str
    description: str
    identifier: str
    experiment: Experiment


def _capabilities(
    fmi_version: int, identifier: str, model_exchange: bool, derivatives: bool
) -> dict[str, dict[str, str]]:
    """The attributes of the ModelExchange (when offered) and CoSimulation elements; `derivatives`: the FMU
    provides directional (and in FMI 3.0 adjoint) derivatives."""
    flag = "true" if derivatives else "false"
    if fmi_version == 2:
        common = {
            "modelIdentifier": identifier,
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": flag,
            "canNotUseMemoryManagementFunctions": "false",
        }
        interfaces = {
            "ModelExchange": {**common, "completedIntegratorStepNotNeeded": "true"},
            "CoSimulation": {
                **common,
                "canHandleVariableCommunicationStepSize": "true",
                "canInterpolateInputs": "false",
                "maxOutputDerivativeOrder": "0",
            },
        }
    else:
        common = {
            "modelIdentifier": identifier,
            "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true",
            "providesDirectionalDerivatives": flag,
            "providesAdjointDerivatives": flag,
        }
        interfaces = {
            "ModelExchange": {**common, "needsCompletedIntegratorStep": "false"},
            "CoSimulation": {
                **common,
                "canHandleVariableCommunicationStepSize": "true",
                "maxOutputDerivativeOrder": "0",
                "providesIntermediateUpdate": "false",
                "canReturnEarlyAfterIntermediateUpdate": "false",
                "hasEventMode": "false",
            },
        }
    if not model_exchange:
        del interfaces["ModelExchange"]
    return interfaces


def _variable_attributes(v: Variable, fmi_version: int) -> dict[str, str]:
    """The typed attributes of a variable (those of the Real/Integer element in FMI 2.0)."""
    integer = v.type == "Integer"
    attrs: dict[str, str] = {}
    if not integer:
        if v.quantity and v.kind != "derivative":
            attrs["quantity"] = v.quantity
        if v.unit:
            attrs["unit"] = v.unit
            if v.display_unit:
                attrs["displayUnit"] = v.display_unit
    if v.kind == "parameter":
        if math.isfinite(v.minimum):
            attrs["min"] = _number(v.minimum, integer)
        if math.isfinite(v.maximum):
            attrs["max"] = _number(v.maximum, integer)
    if v.start is not None:
        attrs["start"] = _number(v.start, integer)
    if v.nominal is not None:
        attrs["nominal"] = _number(v.nominal)
    if v.derivative_of is not None:
        # FMI 2.0: the 1-based index of the state in ModelVariables; FMI 3.0: its value reference
        attrs["derivative"] = str(v.derivative_of + 1 if fmi_version == 2 else v.derivative_of)
    return attrs


def model_description_xml(
    src: ModelHeader,
    guid: str,
    layout: list[Variable],
    dependencies: list[list[int]],
    source_files: list[str],
    tool: str,
    fmi_version: int,
    model_exchange: bool = True,
    derivatives: bool = True,
    initial_dependencies: dict[int, list[int]] | None = None,
) -> str:
    """The modelDescription.xml text. `dependencies[i]` lists the (x, u) indices unknown i depends on, for
    the unknowns (state derivatives, then algebraic variables). `model_exchange`: offer that interface
    besides co-simulation; `derivatives`: the FMU provides directional (and adjoint) derivatives.
    `initial_dependencies`: for each initial unknown's value reference, the value references of the Knowns
    of Initialization Mode it depends on (the FMI standard's Knowns there: inputs, variables with
    initial="exact" such as parameters and exact states, and the independent variable); without it the
    initial unknowns declare no dependencies (a master must assume they depend on every Known)."""
    header = {"fmiVersion": f"{fmi_version}.0", "modelName": src.class_name}
    header["guid" if fmi_version == 2 else "instantiationToken"] = guid
    header |= {
        "description": src.description,
        "generationTool": tool,
        "variableNamingConvention": "structured",
    }
    if fmi_version == 2:
        header["numberOfEventIndicators"] = "0"
    root = ET.Element("fmiModelDescription", header)
    for kind, attributes in _capabilities(fmi_version, src.identifier, model_exchange, derivatives).items():
        element = ET.SubElement(root, kind, attributes)
        if fmi_version == 2:  # FMI 3.0 lists the sources in sources/buildDescription.xml
            files = ET.SubElement(element, "SourceFiles")
            for name in source_files:
                ET.SubElement(files, "File", {"name": name})

    units = sorted({v.unit for v in layout if v.unit and v.type == "Real"})
    if units:
        unit_defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            factor, exponents = parse_unit(unit)
            u = ET.SubElement(unit_defs, "Unit", {"name": unit})
            base = {k: str(e) for k, e in exponents.items()}
            if factor != 1.0:
                base["factor"] = _number(factor)
            ET.SubElement(u, "BaseUnit", base)
            for display, display_factor in DISPLAY_UNITS.get(unit, {}).items():
                ET.SubElement(u, "DisplayUnit", {"name": display, "factor": _number(display_factor)})

    log = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(log, "Category", {"name": name, "description": text})

    exp = src.experiment
    default = {"startTime": _number(exp.start_time), "stopTime": _number(exp.stop_time)}
    if exp.tolerance is not None:
        default["tolerance"] = _number(exp.tolerance)
    if exp.interval is not None:
        default["stepSize"] = _number(exp.interval)
    ET.SubElement(root, "DefaultExperiment", default)

    model_variables = ET.SubElement(root, "ModelVariables")
    for v in layout:
        common = {"name": v.name, "valueReference": str(v.vr)}
        if v.description:
            common["description"] = v.description
        common["causality"] = v.causality
        # Integer parameters (the only Integer variables) are fixed; continuous is for Reals only
        common["variability"] = v.variability
        if v.initial:
            common["initial"] = v.initial
        element_type = TYPE_ELEMENTS[fmi_version][v.type]
        if fmi_version == 2:
            element = ET.SubElement(model_variables, "ScalarVariable", common)
            ET.SubElement(element, element_type, _variable_attributes(v, fmi_version))
        else:
            ET.SubElement(model_variables, element_type, common | _variable_attributes(v, fmi_version))

    _model_structure(root, layout, dependencies, fmi_version, initial_dependencies)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def is_initial_known(v: Variable) -> bool:
    """A Known of Initialization Mode (FMI 2.0 InitialUnknowns, FMI 3.0 InitialUnknown): an input, the
    independent variable, or a variable with initial="exact" (a parameter's default initial is exact)."""
    if v.causality in ("input", "independent"):
        return True
    return (v.initial or ("exact" if v.causality == "parameter" else None)) == "exact"


def _checked_initial_dependencies(
    layout: list[Variable], initial: list[Variable], given: dict[int, list[int]]
) -> dict[int, list[int]]:
    """The dependencies `given` (for the initial unknowns at least; others are not listed) of each initial
    unknown, each dependency a Known of Initialization Mode, sorted."""
    missing = sorted(v.name for v in initial if v.vr not in given)
    if missing:
        raise ValueError(f"initial dependencies: none given for the initial unknowns {missing}")
    checked = {}
    for vr, knowns in ((v.vr, given[v.vr]) for v in initial):
        bad = [layout[k].name for k in knowns if not is_initial_known(layout[k])]
        if bad:
            raise ValueError(
                f"initial dependencies of {layout[vr].name}: {bad} are not Knowns of Initialization Mode "
                '(an input, the independent variable or a variable with initial="exact")'
            )
        checked[vr] = sorted(set(knowns))
    return checked


def _model_structure(
    root,
    layout: list[Variable],
    dependencies: list[list[int]],
    fmi_version: int,
    initial_dependencies: dict[int, list[int]] | None = None,
) -> None:
    """Outputs, state derivatives and initial unknowns with their dependencies from the Jacobian's sparsity.

    FMI 2.0 refers to variables by their 1-based index in ModelVariables, FMI 3.0 by value reference."""
    nx = sum(1 for v in layout if v.kind == "state")
    knowns = [v for v in layout if v.kind == "state"] + [v for v in layout if v.kind == "input"]
    attribute = "index" if fmi_version == 2 else "valueReference"

    def ref(v: Variable) -> str:
        return str(v.vr + 1 if fmi_version == 2 else v.vr)

    def depends_on(columns: list[int]) -> str:
        return " ".join(ref(knowns[j]) for j in columns)

    def unknown_row(v: Variable) -> list[int]:
        return dependencies[v.index] if v.kind == "derivative" else dependencies[nx + v.index]

    outputs = [v for v in layout if v.causality == "output"]
    # states that are outputs depend on themselves only
    output_deps = {v.vr: ([v.index] if v.kind == "state" else unknown_row(v)) for v in outputs}
    # FMI 2.0 orders the outputs as ModelVariables does (the algebraic ones, then states); keep the order
    ordered = [v for v in outputs if v.kind == "algebraic"] + [v for v in outputs if v.kind == "state"]
    derivatives = [v for v in layout if v.kind == "derivative"]
    initial = [v for v in outputs if v.kind == "algebraic"] + derivatives
    initial += [v for v in layout if v.kind == "calculated"]
    initial_deps = None
    if initial_dependencies is not None:
        initial_deps = _checked_initial_dependencies(layout, initial, initial_dependencies)

    def initial_unknown(v: Variable) -> dict[str, str]:
        attributes = {attribute: ref(v)}
        if initial_deps is not None:
            # FMI 2.0 and 3.0 order the list by index / value reference; both follow the value references
            attributes["dependencies"] = " ".join(ref(layout[k]) for k in initial_deps[v.vr])
        return attributes

    structure = ET.SubElement(root, "ModelStructure")
    if fmi_version == 2:
        if ordered:  # the schema forbids an empty Outputs element
            out = ET.SubElement(structure, "Outputs")
            for v in ordered:
                ET.SubElement(
                    out, "Unknown", {attribute: ref(v), "dependencies": depends_on(output_deps[v.vr])}
                )
        if derivatives:  # the schema forbids empty lists
            ders = ET.SubElement(structure, "Derivatives")
            for v in derivatives:
                ET.SubElement(
                    ders, "Unknown", {attribute: ref(v), "dependencies": depends_on(unknown_row(v))}
                )
        if initial:
            init = ET.SubElement(structure, "InitialUnknowns")
            for v in sorted(initial, key=lambda v: v.vr):
                ET.SubElement(init, "Unknown", initial_unknown(v))
        return
    for v in ordered:
        ET.SubElement(structure, "Output", {attribute: ref(v), "dependencies": depends_on(output_deps[v.vr])})
    for v in derivatives:
        ET.SubElement(
            structure,
            "ContinuousStateDerivative",
            {attribute: ref(v), "dependencies": depends_on(unknown_row(v))},
        )
    for v in sorted(initial, key=lambda v: v.vr):
        ET.SubElement(structure, "InitialUnknown", initial_unknown(v))
