"""The import directions between the layers, and between the rooms inside ``pipeline``.

Layers: fmu <- pipeline <- analysis <- the report and the bench. Rooms inside pipeline (docs/architecture.md):
the infrastructure (``run``, ``units``) <- the libraries (``sns``, ``optim``) <- the study (``study``) <- the
co-simulation (``cosim``) <- the steps, exporters and the command line. A module may import its own layer
and room and those below, never one above: the FMU builder knows nothing of the controller, the SNS and the
optimizers know nothing of the study, the study's definitions know nothing of how they are run, and no
analysis module depends on the report. Imports inside functions count (they run too).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

from pipeline.sources import GRAPH, PACKAGES, PROJECT_ROOT

project_imports = GRAPH.imports

#: the top layer: what reads every step's results or times every layer
TOP = ("analysis.__main__", "analysis.bench", "analysis.report", "analysis.report_frequency",
       "analysis.report_replication")  # fmt: skip
LAYERS = ("fmu", "pipeline", "analysis", "top")
#: pipeline's rooms, lowest first; a package not named here is a step (the highest room)
ROOMS = (
    ("pipeline", "pipeline.units", "pipeline.run"),
    ("pipeline.sns", "pipeline.optim"),
    ("pipeline.study",),
    ("pipeline.cosim",),
)
STEP_ROOM = len(ROOMS)
#: the optimizers, side by side on what pipeline.optim's own modules hold for both (problem, settings,
#: checkpoint, progress, history): neither imports the other, and the shared modules import neither
OPTIMIZERS = ("pipeline.optim.pso", "pipeline.optim.cmaes")


def layer(module: str) -> int:
    if module in TOP:
        return LAYERS.index("top")
    return LAYERS.index(module.split(".")[0])


def room(module: str) -> int:
    """The room of a module inside pipeline (None outside pipeline)."""
    if layer(module) != LAYERS.index("pipeline"):
        return None
    for level, packages in enumerate(ROOMS):
        if any(module == p or (p != "pipeline" and module.startswith(p + ".")) for p in packages):
            return level
    return STEP_ROOM


def _modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in sorted((PROJECT_ROOT / package).rglob("*.py")):
            parts = path.relative_to(PROJECT_ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def upward_imports(imports: Mapping[str, Iterable[str]]) -> list[str]:
    """Every import of a layer above the module's, or inside pipeline of a room above its room."""
    found = []
    for module, imported_modules in imports.items():
        for imported in sorted(imported_modules):
            if layer(imported) > layer(module):
                found.append(
                    f"{module} ({LAYERS[layer(module)]}) imports {imported} ({LAYERS[layer(imported)]})"
                )
            elif (
                layer(imported) == layer(module)
                and room(module) is not None
                and room(imported) > room(module)
            ):
                found.append(f"{module} (room {room(module)}) imports {imported} (room {room(imported)})")
    return found


def _optimizer(module: str) -> str | None:
    return next((o for o in OPTIMIZERS if module == o or module.startswith(o + ".")), None)


def sideways_imports(imports: Mapping[str, Iterable[str]]) -> list[str]:
    """Every import inside pipeline.optim of an optimizer by the other one or by the shared modules."""
    found = []
    for module, imported_modules in imports.items():
        if module != "pipeline.optim" and module.startswith("pipeline.optim."):
            for imported in sorted(imported_modules):
                if _optimizer(imported) not in (None, _optimizer(module)):
                    found.append(f"{module} imports {imported}")
    return found


def test_no_module_imports_a_layer_or_a_room_above_its_own():
    assert upward_imports({module: project_imports(path) for module, path in _modules().items()}) == []


@pytest.mark.parametrize(
    ("module", "imported"),
    [
        ("pipeline.sns.model", "pipeline.study.balance"),  # a library importing the study
        ("pipeline.optim.pso.swarm", "pipeline.cosim.master"),
        ("pipeline.study.experiment", "pipeline.cosim.master"),  # the study's definitions importing a runner
        ("pipeline.run.files", "pipeline.sns.model"),  # infrastructure importing a library
        ("pipeline.cosim.master", "pipeline.optimize.run"),  # the co-simulation importing a step
        ("fmu.build", "pipeline.sns.model"),
        ("analysis.peterka", "analysis.report"),
    ],
)
def test_an_upward_import_is_caught(module, imported):
    assert len(upward_imports({module: [imported]})) == 1


def test_neither_optimizer_imports_the_other():
    assert sideways_imports({module: project_imports(path) for module, path in _modules().items()}) == []


@pytest.mark.parametrize(
    ("module", "imported"),
    [
        ("pipeline.optim.cmaes.strategy", "pipeline.optim.pso.result"),  # CMA-ES borrowing the PSO's
        ("pipeline.optim.pso.swarm", "pipeline.optim.cmaes"),
        ("pipeline.optim.history", "pipeline.optim.pso.config"),  # the shared code importing an optimizer
    ],
)
def test_a_sideways_import_is_caught(module, imported):
    assert len(sideways_imports({module: [imported]})) == 1


@pytest.mark.parametrize(
    ("module", "imported"),
    [
        ("analysis.bench", "analysis.protocol"),  # inside a function
        ("analysis.report", "analysis.report_replication"),  # from . import name
        ("pipeline.cosim.cli", "fmu.freshness"),
    ],
)
def test_the_import_scan_sees_every_kind_of_import(module, imported):
    assert imported in project_imports(_modules()[module])


def test_every_named_module_exists():
    modules = set(_modules())
    assert set(TOP) <= modules
    assert {package for packages in ROOMS for package in packages} <= modules
    assert set(OPTIMIZERS) <= modules
