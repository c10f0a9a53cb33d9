"""The import directions between the layers: fmu <- pipeline <- analysis <- the report and the bench.

A module may import its own layer and the layers below it, never one above: the FMU builder knows nothing
of the controller, the co-simulation and optimization know nothing of the analysis, and no analysis module
depends on the report. Imports inside functions count (they run too).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.manifest import PACKAGES, PROJECT_ROOT, project_imports

#: the top layer: what reads every step's results or times every layer
TOP = ("analysis.__main__", "analysis.bench", "analysis.report", "analysis.report_frequency",
       "analysis.report_replication")  # fmt: skip
LAYERS = ("fmu", "pipeline", "analysis", "top")


def layer(module: str) -> int:
    if module in TOP:
        return LAYERS.index("top")
    return LAYERS.index(module.split(".")[0])


def _modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in sorted((PROJECT_ROOT / package).rglob("*.py")):
            parts = path.relative_to(PROJECT_ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def test_no_module_imports_a_layer_above_its_own():
    upward = [
        f"{module} ({LAYERS[layer(module)]}) imports {imported} ({LAYERS[layer(imported)]})"
        for module, path in _modules().items()
        for imported in sorted(project_imports(path))
        if layer(imported) > layer(module)
    ]
    assert upward == []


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


def test_every_top_layer_module_exists():
    assert set(TOP) <= set(_modules())
