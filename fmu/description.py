"""modelDescription.xml for the FMUs the builder makes (FMI 2.0, model exchange and co-simulation)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from .causalize import ExplicitModel
from .units import DISPLAY_UNITS, parse_unit, per_second

LOG_CATEGORIES = {
    "logStatusError": "errors: bad calls, bad arguments, non-finite values",
    "logStatusDiscard": "co-simulation steps the integrator could not complete",
    "logCalls": "every FMI call (debug)",
}


def _real(value: float) -> str:
    return repr(float(value))


def model_description_xml(
    model: ExplicitModel, guid: str, dependencies: list[list[int]], source_files: list[str], tool: str
) -> str:
    """The modelDescription.xml text. `dependencies[i]` lists the (x, u) indices unknown i depends on,
    for the unknowns (state derivatives, then algebraic variables)."""
    src = model.source
    info = src.variables
    nx, nu = len(model.states), len(model.inputs)
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": src.class_name,
            "guid": guid,
            "description": src.description,
            "generationTool": tool,
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    capabilities = {
        "modelIdentifier": src.identifier,
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "true",
        "canNotUseMemoryManagementFunctions": "false",
    }
    for kind, extra in (
        ("ModelExchange", {"completedIntegratorStepNotNeeded": "true"}),
        (
            "CoSimulation",
            {
                "canHandleVariableCommunicationStepSize": "true",
                "canInterpolateInputs": "false",
                "maxOutputDerivativeOrder": "0",
            },
        ),
    ):
        element = ET.SubElement(root, kind, {**capabilities, **extra})
        files = ET.SubElement(element, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", {"name": name})

    # variables in value-reference order: states, derivatives, inputs, parameters, calculated, algebraics
    variables = []  # (name, attributes, real attributes)
    outputs = set(model.outputs)

    def meta(name):
        return info.get(name)

    def real_attrs(name, unit_override=None, **extra):
        v = meta(name)
        attrs = {}
        unit = unit_override if unit_override is not None else (v.unit if v else None)
        if unit:
            attrs["unit"] = unit
            if v and v.display_unit and unit_override is None:
                attrs["displayUnit"] = v.display_unit
        if v and v.quantity and unit_override is None:
            attrs["quantity"] = v.quantity
        attrs.update({k: val for k, val in extra.items() if val is not None})
        return attrs

    def description(name):
        v = meta(name)
        return v.description if v and v.description else None

    for i, name in enumerate(model.states):
        causality = "output" if name in outputs else "local"
        variables.append(
            (
                name,
                {"causality": causality, "variability": "continuous", "initial": "exact"},
                real_attrs(name, start=_real(model.state_start[i]), nominal=_real(model.state_nominal[i])),
                description(name),
            )
        )
    for i, name in enumerate(model.states):
        unit = per_second(meta(name).unit if meta(name) else None)
        variables.append(
            (
                f"der({name})",
                {"causality": "local", "variability": "continuous"},
                {**({"unit": unit} if unit else {}), "derivative": str(i + 1)},
                f"time derivative of {name}",
            )
        )
    for i, name in enumerate(model.inputs):
        variables.append(
            (
                name,
                {"causality": "input", "variability": "continuous"},
                real_attrs(name, start=_real(model.input_start[i])),
                description(name),
            )
        )
    for i, name in enumerate(model.parameters):
        v = meta(name)
        bounds = {}
        if v and math.isfinite(v.minimum):
            bounds["min"] = _real(v.minimum)
        if v and math.isfinite(v.maximum):
            bounds["max"] = _real(v.maximum)
        variables.append(
            (
                name,
                {"causality": "parameter", "variability": "fixed", "initial": "exact"},
                real_attrs(name, **bounds, start=_real(model.parameter_values[i])),
                description(name),
            )
        )
    for name in model.calculated_parameters:
        variables.append(
            (
                name,
                {"causality": "calculatedParameter", "variability": "fixed", "initial": "calculated"},
                real_attrs(name),
                description(name),
            )
        )
    for name in model.algebraics:
        causality = "output" if name in outputs else "local"
        variables.append(
            (
                name,
                {"causality": causality, "variability": "continuous", "initial": "calculated"},
                real_attrs(name),
                description(name),
            )
        )

    units = sorted({attrs["unit"] for _, _, attrs, _ in variables if "unit" in attrs})
    if units:
        unit_defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            factor, exponents = parse_unit(unit)
            u = ET.SubElement(unit_defs, "Unit", {"name": unit})
            base = {k: str(e) for k, e in exponents.items()}
            if factor != 1.0:
                base["factor"] = _real(factor)
            ET.SubElement(u, "BaseUnit", base)
            for display, display_factor in DISPLAY_UNITS.get(unit, {}).items():
                ET.SubElement(u, "DisplayUnit", {"name": display, "factor": _real(display_factor)})

    log = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(log, "Category", {"name": name, "description": text})

    exp = src.experiment
    default = {"startTime": _real(exp.start_time), "stopTime": _real(exp.stop_time)}
    if exp.tolerance is not None:
        default["tolerance"] = _real(exp.tolerance)
    if exp.interval is not None:
        default["stepSize"] = _real(exp.interval)
    ET.SubElement(root, "DefaultExperiment", default)

    model_variables = ET.SubElement(root, "ModelVariables")
    for vr, (name, attrs, real, desc) in enumerate(variables):
        element = ET.SubElement(model_variables, "ScalarVariable", {"name": name, "valueReference": str(vr)})
        if desc:
            element.set("description", desc)
        for key, value in attrs.items():
            element.set(key, value)
        ET.SubElement(element, "Real", real)

    # ModelStructure, with dependencies from the Jacobian's sparsity (indices are 1-based)
    def known_index(j: int) -> int:
        return j + 1 if j < nx else 2 * nx + (j - nx) + 1  # states come first, inputs after the derivatives

    def dependency_list(deps: list[int]) -> str:
        return " ".join(str(known_index(j)) for j in deps)

    first_alg = 2 * nx + nu + len(model.parameters) + len(model.calculated_parameters)
    structure = ET.SubElement(root, "ModelStructure")
    unknown_outputs = []
    for k, name in enumerate(model.algebraics):
        if name in outputs:
            unknown_outputs.append((first_alg + k + 1, dependencies[nx + k]))
    for i, name in enumerate(model.states):
        if name in outputs:
            unknown_outputs.append((i + 1, [i]))
    if unknown_outputs:  # the schema forbids an empty Outputs element
        out = ET.SubElement(structure, "Outputs")
        for index, deps in unknown_outputs:
            ET.SubElement(out, "Unknown", {"index": str(index), "dependencies": dependency_list(deps)})
    ders = ET.SubElement(structure, "Derivatives")
    for i in range(nx):
        ET.SubElement(
            ders,
            "Unknown",
            {
                "index": str(nx + i + 1),
                "dependencies": " ".join(str(known_index(j)) for j in dependencies[i]),
            },
        )
    initial = ET.SubElement(structure, "InitialUnknowns")
    initial_indices = [index for index, _ in unknown_outputs if index > nx]
    initial_indices += [nx + i + 1 for i in range(nx)]
    first_calc = 2 * nx + nu + len(model.parameters)
    initial_indices += [first_calc + k + 1 for k in range(len(model.calculated_parameters))]
    for index in sorted(initial_indices):
        ET.SubElement(initial, "Unknown", {"index": str(index)})

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
