"""Know whether a built FMU still matches its sources, without re-running the builder.

Each FMU carries resources/build-info.json with a digest of every input of the build: the Modelica
library (every .mo and package.order file) and the builder's sources, which fmu.sources computes from the
import closure of the module the build runs (fmu.build) and the C sources beside it, each by its path
inside the library or the packages' folder and its contents (`source_files`). An FMU whose digest differs
from the current sources is stale and is refused (`require_current_fmu`) or rebuilt (`python -m fmu build`)
rather than used. Make's FMU rules take their prerequisites from the same list (`python -m fmu sources
--makefile`), so make and this digest agree on which edits make an FMU stale.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from fmu.paths import MODELICA_DIR, build_hint, default_fmu
from fmu.sources import builder_sources, named_digest

BUILD_INFO = "resources/build-info.json"
#: where `make fmu` puts the study's plant: the commands' default (fmu.paths.build_dir)
DEFAULT_PLANT_FMU = default_fmu("BlockPerson")
#: and its driven-platform plant, Peterka's protocol's
DEFAULT_DRIVEN_FMU = default_fmu("BlockPersonDrivenPlatform")


def default_plant_fmu(path: Path | None) -> Path:
    """`path`, or the project's plant FMU (DEFAULT_PLANT_FMU) when it is None."""
    return Path(path) if path is not None else DEFAULT_PLANT_FMU


def plant_fmu_help() -> str:
    """The --fmu help text the commands share."""
    return f"plant FMU (default: {DEFAULT_PLANT_FMU}, made by {build_hint('BlockPerson')})"


def source_files(modelica_dir: Path = MODELICA_DIR) -> list[tuple[str, Path]]:
    """Every input of an FMU build as (name, path) (fmu.sources.builder_sources): the name is the path
    inside the Modelica library (``BalancePlant/...``) or inside the packages' folder (``fmu/...``), so the
    digest does not depend on where the project lies."""
    return builder_sources(modelica_dir)


def source_digest(modelica_dir: Path = MODELICA_DIR) -> str:
    """sha256 over the Modelica library and the builder's sources (names and contents, source_files)."""
    return named_digest(source_files(modelica_dir))


def read_build_info(fmu: Path) -> dict | None:
    """The build record stored in an FMU, or None when the file is missing or unreadable."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            return json.loads(archive.read(BUILD_INFO))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return None


def is_fresh(fmu: Path, modelica_dir: Path = MODELICA_DIR) -> bool:
    """True when the FMU exists and was built from the current sources."""
    info = read_build_info(fmu)
    return info is not None and info.get("source_digest") == source_digest(modelica_dir)


def require_current_fmu(path: Path, modelica_dir: Path = MODELICA_DIR) -> None:
    """Refuse a missing FMU, and an FMU this project built from sources that have changed since.

    An FMU without this project's build record (built by another tool) is accepted as it is.
    """
    path = Path(path)
    if path.is_dir():
        raise OSError(f"plant FMU {path} is a folder; expected an .fmu file (e.g. {DEFAULT_PLANT_FMU})")
    if not path.is_file():
        raise OSError(f"plant FMU {path} does not exist; build it with {build_hint(path.stem)}")
    info = read_build_info(path)
    if info is not None and info.get("source_digest") != source_digest(modelica_dir):
        raise OSError(
            f"{path} is stale: it was built from Modelica or builder sources that have changed since; "
            f"rebuild it with {build_hint(path.stem)}"
        )
