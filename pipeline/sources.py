"""The project's sources rule: which files of fmu, pipeline and analysis a piece of code is computed from.

The mechanism is fmu.sources' (the import closure of the code's entry modules and the data beside them);
this module gives it the project's packages and its data folders that are not read by whoever lies beside
them. The manifest's steps, make's prerequisites (pipeline.manifest) and the optimizations' run
identities (pipeline.optimize.run) all take their sources from here, so they agree.

It is a module of its own, not part of pipeline.manifest, so that a run identity's sources do not include
the manifest's table of steps.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from fmu.paths import PACKAGES_ROOT
from fmu.sources import ImportGraph, named_digest, relative_names
from pipeline.study.profile import PROFILE_DIR

#: the installed (or checked-out) project: the parent of the fmu, pipeline and analysis packages
PROJECT_ROOT = PACKAGES_ROOT
PACKAGES = ("fmu", "pipeline", "analysis")
#: data folders read by one module only (a source where that module is), or by none (None): the profiles
#: are not sources (a run names its profile, an input file of the steps that read it)
READ_BY = {
    PROFILE_DIR: None,
    PACKAGES_ROOT / "analysis" / "templates": PACKAGES_ROOT / "analysis" / "report.py",
    PACKAGES_ROOT / "analysis" / "c": PACKAGES_ROOT / "analysis" / "bench_floor.py",
}
GRAPH = ImportGraph(PACKAGES, PROJECT_ROOT, READ_BY)


def command_sources(module: str, entry: Iterable[str]) -> tuple[Path, ...]:
    """The sources of a command of ``python -m <module>`` that `entry` implements: the entry modules'
    closure and data, and the dispatcher (``<module>/__main__.py``) by its own content only, as it imports
    each command's code only when that command runs."""
    return tuple(sorted({*GRAPH.sources(entry), PROJECT_ROOT / module / "__main__.py"}))


def sources_digest(files: Iterable[Path]) -> str:
    """sha256 over the files by their paths inside the project and their contents."""
    return named_digest(relative_names(sorted(files), PROJECT_ROOT))
