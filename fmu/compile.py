"""Compile C sources into a shared library (gcc), for the FMUs and for the compiled closed loop.

This module imports nothing heavy (no pymoca, no CasADi): the closed loop's worker processes compile
through it without loading the Modelica front end.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import fmpy

#: the FMI headers that fmpy ships (both versions)
HEADER_DIR = Path(fmpy.__file__).resolve().parent / "c-code"


def compile_shared_library(
    sources: list[Path],
    output: Path,
    include_dirs: list[Path],
    hide_symbols: bool,
    extra_flags: tuple[str, ...] = (),
) -> None:
    """Compile C sources into a shared library with gcc (-O3, C99, the FMI headers on the include path).

    hide_symbols: export only what the sources mark visible (the FMI functions of an FMU); extra_flags: more
    compiler options (macro definitions, code generation, libraries to link), after the sources.
    """
    output.parent.mkdir(parents=True, exist_ok=True)
    command = [
        "gcc",
        "-shared",
        "-fPIC",
        "-O3",
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Wno-unused-parameter",
        *(["-fvisibility=hidden"] if hide_symbols else []),
        *[f"-I{d}" for d in [HEADER_DIR, *include_dirs]],
        *[str(s) for s in sources],
        *extra_flags,
        "-o",
        str(output),
        "-lm",
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"compiling {output.name} failed:\n{' '.join(command)}\n{result.stderr}")
