"""The sources of a piece of the project: the files whose contents can change what it makes.

One mechanism decides staleness everywhere: the sources of something are the files of the modules it runs
(its entry modules and every project module they import, transitively, imports inside functions
included, with the ``__init__`` files of their packages) and the data files that lie beside those modules
(in their package folders and in those folders' non-package subfolders: ``c/``, ``experiments/``,
``data/``). The FMU builder's freshness (:mod:`fmu.freshness`), the manifest's steps and the controller FMU
(:mod:`pipeline.manifest`), the run identities of the optimizations and make's prerequisites (the
makefiles that ``python -m fmu sources`` and ``python -m pipeline makefile`` write) all ask this module.

It lives in ``fmu``, the lowest layer, so that the FMU builder can use it (``fmu`` imports only ``fmu``);
the layers above call it with their own packages. Nothing here imports them: a package is a name.
"""

from __future__ import annotations

import ast
import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from fmu.paths import MODELICA_DIR, PACKAGES_ROOT

#: the kinds of file beside a module that its code reads
DATA_SUFFIXES = (".toml", ".c", ".h", ".mo", ".order", ".csv", ".json", ".md", ".html", ".css", ".js")
#: the files of the Modelica library that a build reads: the classes and the packages' order
MODELICA_SUFFIXES = (".mo", ".order")
#: the module the FMU builder runs: `python -m fmu build` calls fmu.build.build_fmu, and the command line
#: only passes its options on
BUILDER_ENTRY = ("fmu.build",)


class SourcesError(ValueError):
    """A module name that is not a module of the packages searched."""


@dataclass(frozen=True)
class ImportGraph:
    """The project modules of `packages` under `root` and the imports between them.

    read_by: data folders read by one module only (they are a source where that module is: its path is
    the value), or by none (None: e.g. the profiles, which a run names as an input file)."""

    packages: tuple[str, ...]
    root: Path = PACKAGES_ROOT
    read_by: Mapping[Path, Path | None] = field(default_factory=dict)

    def __hash__(self) -> int:  # for the caches; read_by is fixed at construction
        return hash((self.packages, self.root, tuple(sorted(self.read_by.items(), key=str))))

    def module_file(self, name: str) -> Path | None:
        """The file of the project module `name`, or None when it is not one (a library's module)."""
        parts = name.split(".")
        if parts[0] not in self.packages:
            return None
        base = self.root.joinpath(*parts)
        for candidate in (base / "__init__.py", base.with_suffix(".py")):
            if candidate.is_file():
                return candidate
        return None

    def module_name(self, path: Path) -> str:
        parts = path.relative_to(self.root).with_suffix("").parts
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    def imports(self, path: Path) -> frozenset[str]:
        """The project modules a source file imports anywhere in it (also inside functions)."""
        stat = Path(path).stat()
        # parsed once per version of the file: a long-lived process sees an import added since
        return _imports(self, path, stat.st_mtime_ns, stat.st_size)

    def closure(self, entry: Iterable[str]) -> list[Path]:
        """The source files of the entry modules and of every project module they import, transitively
        (a module's packages' __init__ files included: importing a module runs them)."""
        todo = [p for name in entry for p in _with_parents(name)]
        seen: dict[str, Path] = {}
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            path = self.module_file(name)
            if path is None:
                raise SourcesError(f"{name!r} is not a module of {', '.join(self.packages)} in {self.root}")
            seen[name] = path
            for imported in self.imports(path):
                todo.extend(_with_parents(imported))
        return sorted(seen.values())

    def data_files(self, modules: Iterable[Path]) -> list[Path]:
        """The data files beside the modules: in their package folders and those folders' non-package
        subfolders, but for the folders of read_by whose reader is not among the modules."""
        modules = set(modules)
        found = set()
        for folder in {m.parent for m in modules}:
            for path in folder.iterdir():
                if path.is_dir():
                    if (
                        path.name != "__pycache__"
                        and not (path / "__init__.py").is_file()
                        and (path not in self.read_by or self.read_by[path] in modules)
                    ):
                        found.update(
                            p for p in path.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                        )
                elif path.suffix in DATA_SUFFIXES:
                    found.add(path)
        return sorted(p for p in found if p.suffix in DATA_SUFFIXES)

    def sources(self, entry: Iterable[str]) -> tuple[Path, ...]:
        """The modules the entry modules run and the data files beside them."""
        modules = self.closure(entry)
        return tuple(sorted({*modules, *self.data_files(modules)}))


@cache
def _imports(graph: ImportGraph, path: Path, mtime_ns: int, size: int) -> frozenset[str]:
    name = graph.module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            found.add(origin)
            found.update(f"{origin}.{alias.name}" for alias in node.names)  # submodules among the names
    return frozenset(m for m in found if graph.module_file(m) is not None)


def _with_parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


def named_digest(files: Iterable[tuple[str, Path]]) -> str:
    """sha256 over (name, contents) pairs: the names, not the files' paths, so that the digest does not
    depend on where the project lies."""
    digest = hashlib.sha256()
    for name, path in files:
        data = Path(path).read_bytes()
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def relative_names(files: Iterable[Path], root: Path) -> list[tuple[str, Path]]:
    """Each file by its path inside `root` (posix), for named_digest."""
    return [(Path(p).relative_to(root).as_posix(), Path(p)) for p in files]


def builder_sources(modelica_dir: Path = MODELICA_DIR, root: Path = PACKAGES_ROOT) -> list[tuple[str, Path]]:
    """Every input of an FMU build as (name, path): the Modelica library's classes, by their path inside
    the library (``BalancePlant/...``), and the sources of the builder (the import closure of
    BUILDER_ENTRY in the fmu package and the C sources beside it), by their path inside the packages'
    folder (``fmu/...``): the names do not depend on where the project or the library lies."""
    modelica_dir = Path(modelica_dir).resolve()
    # an installed fmu package carries the library beside its modules; it is named as the library here
    graph = ImportGraph(("fmu",), root, {modelica_dir: None})
    library = sorted(p for p in modelica_dir.rglob("*") if p.is_file() and p.suffix in MODELICA_SUFFIXES)
    return relative_names(library, modelica_dir) + relative_names(graph.sources(BUILDER_ENTRY), root)


def makefile(variable: str, target: str, files: Iterable[Path], root: Path = PACKAGES_ROOT) -> str:
    """A make fragment that sets `variable` to the files (relative to `root`, where make runs, when they
    lie in it) and remakes `target` (the fragment itself) when any of them, or a folder holding them,
    changes: a new import can only appear by editing a file already listed, and a new data file beside
    them changes its folder's time."""

    def name(path: Path) -> str:
        path = Path(path)
        return path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)

    files = sorted({Path(p) for p in files})
    folders = sorted({p.parent for p in files})
    listed = " \\\n\t".join(name(p) for p in files)
    return (
        f"# Written by the project's sources authority (fmu/sources.py); do not edit.\n"
        f"{variable} := \\\n\t{listed}\n"
        # a folder as "<folder>/.": its bare name may be a target of the Makefile's (fmu, pipeline)
        f"{target}: $({variable}) \\\n\t" + " \\\n\t".join(f"{name(p)}/." for p in folders) + "\n"
    )
