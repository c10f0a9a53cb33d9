"""Build an FMI 2.0 or FMI 3.0 FMU (model exchange + co-simulation) from a Modelica model of the library.

Route: pymoca flattens the model into a CasADi DAE (modelica.py); the DAE is solved for an explicit ODE
(causalize.py); CasADi generates C for the right-hand side, its Jacobians, the algebraic variables and the
calculated parameters; the version-neutral core (c/fmu_core.c), the ODE model kind (c/ode_model.c) with its
stiff integrator (c/rosenbrock.c) and the FMI version's adapter (c/fmi2_functions.c or c/fmi3_functions.c)
are compiled with it into binaries/<platform>/<id>.so. The value-reference layout (layout.py) goes into
both model_info.h and modelDescription.xml; sources/ carries everything needed to rebuild the binary.

`write_fmu` packages any model kind on that core: the plants here, the SNS controller in
pipeline/cosim/controller_fmu.py.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import pymoca

from fmu.causalize import ExplicitModel, causalize
from fmu.compile import compile_shared_library
from fmu.description import model_description_xml
from fmu.freshness import BUILD_INFO, is_fresh, read_build_info, source_digest
from fmu.layout import LayoutSource, Variable, c_double, c_table, variable_layout
from fmu.modelica import MODELICA_DIR, load_model, resolve_class_name

C_DIR = Path(__file__).resolve().parent / "c"
CORE_SOURCES = ("model.h", "fmu_core.h", "fmu_core.c")
#: the C sources of the plants' model kind (an ODE integrated by the Rosenbrock method); the .c files are
#: included into the unity build in this order
ODE_MODEL_SOURCES = ("rosenbrock.h", "rosenbrock.c", "ode_model.c")
#: the adapter of each FMI version, and where its binaries go (the platform names of the standard)
ADAPTERS = {2: "fmi2_functions.c", 3: "fmi3_functions.c"}
PLATFORMS = {2: "linux64", 3: "x86_64-linux"}
FMI_VERSIONS = tuple(ADAPTERS)
MAX_STEPS_PER_COMMUNICATION_STEP = 100_000
DEFAULT_TOLERANCE = 1e-6


@dataclass
class BuiltFmu:
    """Where a build put its FMU, and what went into it."""

    path: Path
    model: ExplicitModel
    guid: str
    fmi_version: int


def _dense_jacobian(expr: ca.SX, wrt: ca.SX) -> ca.SX:
    return ca.densify(ca.jacobian(expr, wrt))


def casadi_functions(model: ExplicitModel) -> list[ca.Function]:
    """The functions the C wrapper calls, each of (time, x, u, p) unless stated."""
    x, u, t = model.x, model.u, model.time
    known = ca.vertcat(x, u)
    unknown = ca.vertcat(model.xdot, model.z)
    return [
        model.function("eq_ode", {"xdot": model.xdot}),
        # the start of an integrator step: the derivatives with their Jacobians, whose shared subexpressions
        # are computed once (15 % fewer instructions per step than separate functions)
        model.function(
            "eq_ode_jacobian",
            {
                "xdot": model.xdot,
                "dfdx": _dense_jacobian(model.xdot, x),
                "dfdt": _dense_jacobian(model.xdot, t),
            },
        ),
        model.function("eq_algebraic", {"z": model.z}),
        # the end of a co-simulation step: the derivatives and the outputs an importer reads next, together
        model.function("eq_ode_algebraic", {"xdot": model.xdot, "z": model.z}),
        model.function("eq_full_jacobian", {"jac": _dense_jacobian(unknown, known)}),
        ca.Function("eq_calculated_parameters", [model.p], [model.p_calc], ["p"], ["p_calc"]),
    ]


def dependency_pattern(model: ExplicitModel) -> list[list[int]]:
    """For each unknown (derivatives, then algebraics): indices into (x, u) it depends on."""
    unknown = ca.vertcat(model.xdot, model.z)
    sparsity = ca.jacobian(unknown, ca.vertcat(model.x, model.u)).sparsity()
    rows, cols = sparsity.get_triplet()
    deps: list[list[int]] = [[] for _ in range(unknown.numel())]
    for r, c in zip(rows, cols, strict=True):
        deps[r].append(c)
    return [sorted(d) for d in deps]


def initial_dependency_pattern(model: ExplicitModel, layout: list[Variable]) -> dict[int, list[int]]:
    """For each variable of Initialization Mode that the model computes (the state derivatives, the algebraic
    variables, the calculated parameters; by value reference), the value references of the Knowns there it
    depends on, from the sparsity of their Jacobian: the states (initial="exact": the start values are the
    initial states, nothing solves for them), the inputs, the parameters and time (a variable of the FMU in
    FMI 3.0 only)."""
    vr = {(v.kind, v.index): v.vr for v in layout}
    columns = (
        [("state", i) for i in range(model.x.numel())]
        + [("input", i) for i in range(model.u.numel())]
        + [("parameter", i) for i in range(model.p.numel())]
        + [("time", 0)]
    )
    rows = (
        [("derivative", i) for i in range(model.xdot.numel())]
        + [("algebraic", i) for i in range(model.z.numel())]
        + [("calculated", i) for i in range(model.p_calc.numel())]
    )
    unknowns = ca.vertcat(model.xdot, model.z, model.p_calc)
    knowns = ca.vertcat(model.x, model.u, model.p, model.time)
    deps: dict[int, list[int]] = {vr[r]: [] for r in rows}
    for r, c in zip(*ca.jacobian(unknowns, knowns).sparsity().get_triplet(), strict=True):
        if columns[c] in vr:  # time has no variable in FMI 2.0
            deps[vr[rows[r]]].append(vr[columns[c]])
    return {k: sorted(v) for k, v in deps.items()}


def _c_array(name: str, values: list[float]) -> str:
    body = ", ".join(c_double(v) for v in values) if values else "0"
    return f"static const double {name}[LEN({len(values)})] = {{{body}}};\n"


#: the storage sizes of model_info.h, counted from the layout: macro -> layout kind
SIZE_MACROS = {
    "NX": "state",
    "NXD": "discrete_state",
    "NU": "input",
    "NP": "parameter",
    "NPC": "calculated",
    "NZ": "algebraic",
}


def model_info_header(
    model: LayoutSource,
    title: str,
    identifier: str,
    guid: str,
    functions: list[ca.Function],
    layout: list[Variable],
    model_exchange: bool,
    extra: str = "",
) -> str:
    """model_info.h: sizes, the value-reference table, start values and nominals (model.h declares them);
    `extra` adds the model kind's own definitions."""
    counts = {macro: sum(1 for v in layout if v.kind == kind) for macro, kind in SIZE_MACROS.items()}
    lines = [
        f"/* Generated by the balance-fmu builder for {title}. Do not edit. */",
        "#ifndef BALANCE_MODEL_INFO_H",
        "#define BALANCE_MODEL_INFO_H",
        "#include <math.h>",
        '#include "model.h"',
        f'#define MODEL_IDENTIFIER_STRING "{identifier}"',
        f'#define MODEL_GUID "{guid}"',
        *(f"#define {macro} {n}" for macro, n in counts.items()),
        f"#define N_VARIABLES {len(layout)}",
        f"#define HAS_MODEL_EXCHANGE {int(model_exchange)}",
        f"#define DEFAULT_TOLERANCE {DEFAULT_TOLERANCE!r}",
        f"#define MAX_STEPS_PER_COMMUNICATION_STEP {MAX_STEPS_PER_COMMUNICATION_STEP}L",
        f"#define WORK_ARG {max(f.sz_arg() for f in functions)}",
        f"#define WORK_RES {max(f.sz_res() for f in functions)}",
        f"#define WORK_IW {max(max(f.sz_iw() for f in functions), 1)}",
        f"#define WORK_W {max(max(f.sz_w() for f in functions), 1)}",
        "",
    ]
    text = "\n".join(lines)
    text += _c_array("X_START", model.state_start)
    text += _c_array("XD_START", model.discrete_start)
    text += _c_array("X_NOMINAL", model.state_nominal)
    text += _c_array("U_START", model.input_start)
    text += _c_array("P_START", model.parameter_values)
    text += c_table(layout)
    text += extra
    text += "#endif\n"
    return text


#: the macro that prefixes the FMI functions' names when an FMU's sources are compiled into a program with
#: other FMUs (the standard's fmi2Functions.h / fmi3Functions.h read it)
FUNCTION_PREFIX = {2: "FMI2_FUNCTION_PREFIX", 3: "FMI3_FUNCTION_PREFIX"}

UNITY_SOURCE = """/* One translation unit: the generated model code, the model kind, the integrator, the core
 * and the FMI adapter. Everything but the FMI functions has internal linkage (FMU_INTERNAL, model.h; the
 * generated functions through CASADI_SYMBOL_EXPORT), so that the binary exports the FMI functions only,
 * whichever compiler flags rebuild it, and the sources of several FMUs link into one program: compile each
 * with its own {prefix}, such as -D{prefix}={identifier}_, and call {identifier}_fmi{version}DoStep, ...
 * The generated code's helper functions (casadi_fmax, ...), which it defines with external linkage, take
 * that prefix too. The system headers come first so that their declarations keep default visibility. */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#if !defined(_WIN32)
#include <pthread.h>
#endif
/* unused: the core offers what both FMI versions' adapters need, and CasADi adds metadata functions to
 * each generated one, so not every internal function is called */
#if defined(__GNUC__)
#define FMU_INTERNAL static __attribute__((unused))
#else
#define FMU_INTERNAL static
#endif
#define CASADI_SYMBOL_EXPORT FMU_INTERNAL
#if defined({prefix})
#define FMU_PASTE(a, b) a##b
#define FMU_PASTE_EXPANDED(a, b) FMU_PASTE(a, b)
#define CASADI_CODEGEN_PREFIX
#define CODEGEN_PREFIX FMU_PASTE_EXPANDED({prefix}, casadi_)
#endif
#if defined(__GNUC__)
#pragma GCC visibility push(hidden)
#endif
#include "model_equations.c"
{model_kind}
#include "fmu_core.c"
#if defined(__GNUC__)
#pragma GCC visibility pop
#endif
#include "{adapter}"
"""


@dataclass
class ModelSources:
    """What a model kind contributes to an FMU's C sources."""

    #: the CasADi functions its C calls, generated into model_equations.c
    functions: list[ca.Function]
    #: model_info.h (model_info_header)
    model_info: str
    #: its own files of fmu/c/, the .c files included in this order
    kind_sources: tuple[str, ...]


def generate_sources(kind: ModelSources, identifier: str, fmi_version: int, out_dir: Path) -> list[str]:
    """Write the FMU's C sources into out_dir; return the file to compile (a unity build)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    # with_export: each generated function is declared with CASADI_SYMBOL_EXPORT, which the unity build
    # defines as static
    generator = ca.CodeGenerator("model_equations.c", {"with_header": True, "with_export": True})
    for f in kind.functions:
        generator.add(f)
    generator.generate(str(out_dir) + "/")
    (out_dir / "model_info.h").write_text(kind.model_info)
    for name in (*CORE_SOURCES, *kind.kind_sources, ADAPTERS[fmi_version]):
        shutil.copyfile(C_DIR / name, out_dir / name)
    includes = "\n".join(f'#include "{name}"' for name in kind.kind_sources if name.endswith(".c"))
    unity = UNITY_SOURCE
    for key, value in {
        "prefix": FUNCTION_PREFIX[fmi_version],
        "identifier": identifier,
        "version": str(fmi_version),
        "model_kind": includes,
        "adapter": ADAPTERS[fmi_version],
    }.items():
        unity = unity.replace("{" + key + "}", value)
    (out_dir / "fmu_unity.c").write_text(unity)
    return ["fmu_unity.c"]


def c_sources_digest(kind_sources: tuple[str, ...], fmi_version: int) -> bytes:
    """The C files of the core, the model kind and the adapter, for a GUID."""
    return b"".join(
        (C_DIR / name).read_bytes() for name in (*CORE_SOURCES, *kind_sources, ADAPTERS[fmi_version])
    )


def build_description_xml(identifier: str, sources: list[str]) -> str:
    """sources/buildDescription.xml (FMI 3.0): how to compile the shipped sources."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": identifier})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in sources:
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def compute_guid(model: ExplicitModel, fmi_version: int) -> str:
    """A GUID derived from the model's equations and metadata, so equal sources give equal GUIDs."""
    digest = hashlib.sha256()
    digest.update(f"{model.source.class_name} FMI {fmi_version}".encode())
    for expr in (model.xdot, model.z, model.p_calc):
        digest.update(str(expr).encode())
    for values in (model.states, model.inputs, model.parameters, model.algebraics, model.outputs):
        digest.update(json.dumps(values).encode())
    for values in (model.state_start, model.input_start, model.parameter_values, model.parameter_types):
        digest.update(json.dumps(values).encode())
    digest.update(c_sources_digest(ODE_MODEL_SOURCES, fmi_version))
    return guid_of(digest)


def guid_of(digest) -> str:
    """A GUID from a hashlib digest of everything that makes the FMU."""
    return "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"


def documentation_html(model: ExplicitModel, fmi_version: int) -> str:
    """documentation/index.html: what the FMU is, its variables and units."""
    info = model.source.variables
    rows = []
    for group, names in (
        ("input", model.inputs),
        ("output", model.outputs),
        ("state", model.states),
        ("parameter", model.parameters),
        ("calculated parameter", model.calculated_parameters),
    ):
        for n in names:
            v = info.get(n)
            unit = (v.unit or "") if v else ""
            desc = (v.description or "") if v else ""
            rows.append(f"<tr><td>{group}</td><td><code>{n}</code></td><td>{unit}</td><td>{desc}</td></tr>")
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>{model.source.identifier}</title></head><body>"
        f"<h1>{model.source.class_name}</h1><p>{model.source.description}</p>"
        f"<p>FMI {fmi_version}.0 FMU for model exchange and co-simulation, generated from the Modelica "
        "library "
        "<code>BalancePlant</code> by pymoca and CasADi. The co-simulation side integrates with an adaptive, "
        "L-stable Rosenbrock method (Shampine and Reichelt's ode23s) using the generated Jacobian; "
        f"its relative tolerance is the tolerance given to {SETUP_FUNCTION[fmi_version]} (default "
        f"{DEFAULT_TOLERANCE:g}), and the absolute tolerance of each state is that times its nominal value. "
        "Inputs are held constant over a communication step.</p>"
        "<table border='1'><tr><th>kind</th><th>name</th><th>unit</th><th>description</th></tr>"
        + "".join(rows)
        + "</table></body></html>\n"
    )


SETUP_FUNCTION = {2: "fmi2SetupExperiment", 3: "fmi3EnterInitializationMode"}


def build_fmu(name: str, out_dir: Path, modelica_dir: Path = MODELICA_DIR, fmi_version: int = 2) -> BuiltFmu:
    """Build <out_dir>/<identifier>.fmu, an FMI `fmi_version`.0 FMU, from the Modelica class `name`."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi_version!r} is not supported; expected one of {FMI_VERSIONS}")
    model = causalize(load_model(name, modelica_dir))
    guid = compute_guid(model, fmi_version)
    identifier = model.source.identifier
    layout = variable_layout(model, with_time=fmi_version == 3)
    functions = casadi_functions(model)
    info = model_info_header(
        model, model.source.class_name, identifier, guid, functions, layout, model_exchange=True
    )
    xml = model_description_xml(
        model.source,
        guid,
        layout,
        dependency_pattern(model),
        [UNITY_FILE],
        tool_name(),
        fmi_version,
        initial_dependencies=initial_dependency_pattern(model, layout),
    )
    build_info = {
        "class_name": model.source.class_name,
        "fmi_version": fmi_version,
        "guid": guid,
        "source_digest": source_digest(modelica_dir),
        "tool": tool_name(),
    }
    path = write_fmu(
        out_dir,
        identifier,
        fmi_version,
        ModelSources(functions, info, ODE_MODEL_SOURCES),
        xml,
        build_info,
        documentation_html(model, fmi_version),
    )
    return BuiltFmu(path=path, model=model, guid=guid, fmi_version=fmi_version)


def ensure_fmu(name: str, out_dir: Path, modelica_dir: Path = MODELICA_DIR, fmi_version: int = 2) -> Path:
    """Path of an up-to-date FMI `fmi_version`.0 FMU for the class `name` in out_dir, building it when
    missing or stale."""
    class_name = resolve_class_name(name, modelica_dir)
    path = out_dir / f"{class_name.rsplit('.', 1)[-1]}.fmu"
    info = read_build_info(path)
    if not is_fresh(path, modelica_dir) or info.get("fmi_version", 2) != fmi_version:
        build_fmu(class_name, out_dir, modelica_dir, fmi_version)
    return path


UNITY_FILE = "fmu_unity.c"
#: the date of every archive member (the earliest a zip can hold)
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_fmu(
    out_dir: Path,
    identifier: str,
    fmi_version: int,
    kind: ModelSources,
    model_description: str,
    build_info: dict,
    documentation: str,
) -> Path:
    """Compile the sources and write <out_dir>/<identifier>.fmu, atomically (no reader sees half an FMU)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{identifier}-") as tmp:
        root = Path(tmp)
        sources = generate_sources(kind, identifier, fmi_version, root / "sources")
        assert sources == [UNITY_FILE]
        binary = root / "binaries" / PLATFORMS[fmi_version] / f"{identifier}.so"
        compile_shared_library(
            [root / "sources" / f for f in sources], binary, [root / "sources"], hide_symbols=True
        )
        (root / "modelDescription.xml").write_text(model_description)
        if fmi_version == 3:
            (root / "sources" / "buildDescription.xml").write_text(build_description_xml(identifier, sources))
        (root / BUILD_INFO).parent.mkdir(parents=True)
        (root / BUILD_INFO).write_text(json.dumps(build_info, indent=2) + "\n")
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(documentation)
        fmu_path = out_dir / f"{identifier}.fmu"
        tmp_fmu = fmu_path.with_suffix(f".fmu.{os.getpid()}.tmp")
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    # a fixed date and mode: the archive is a function of its contents (a reproducible build)
                    entry = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=ZIP_DATE)
                    entry.external_attr = 0o644 << 16
                    entry.compress_type = zipfile.ZIP_DEFLATED
                    archive.writestr(entry, path.read_bytes())
        tmp_fmu.replace(fmu_path)
    return fmu_path


def tool_name() -> str:
    return f"balance-fmu builder (pymoca {pymoca.__version__}, CasADi {ca.__version__})"
