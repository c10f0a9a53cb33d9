"""Know whether a built FMU still matches its sources, without re-running the builder.

Each FMU carries resources/build-info.json with a digest of every input of the build: the Modelica
library and the builder itself (its Python and C sources). An FMU whose digest differs from the current
sources is stale and is rebuilt (or reported) rather than used.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

from .modelica import MODELICA_DIR, resolve_class_name

BUILDER_DIR = Path(__file__).resolve().parent
PROJECT_DIR = BUILDER_DIR.parent
# the builder's files whose content shapes an FMU (checks and command-line code do not)
BUILDER_FILES = ("modelica.py", "causalize.py", "layout.py", "build.py", "description.py", "units.py")
BUILD_INFO = "resources/build-info.json"
#: where `make fmu` puts the study's plant: the commands' default, in the project (not the current folder)
DEFAULT_PLANT_FMU = PROJECT_DIR / "build" / "fmu" / "BlockPerson.fmu"


def default_plant_fmu(path: Path | None) -> Path:
    """`path`, or the project's plant FMU (DEFAULT_PLANT_FMU, looked up now) when it is None."""
    return Path(path) if path is not None else DEFAULT_PLANT_FMU


def plant_fmu_help() -> str:
    """The --fmu help text the commands share."""
    return "plant FMU (default: the project's build/fmu/BlockPerson.fmu, made by `make fmu`)"


def source_digest(modelica_dir: Path = MODELICA_DIR) -> str:
    """sha256 over the Modelica library and the builder's sources (paths and contents)."""
    digest = hashlib.sha256()
    files = sorted(p for p in modelica_dir.rglob("*") if p.is_file() and p.suffix in (".mo", ".order", ""))
    files += [BUILDER_DIR / name for name in BUILDER_FILES]
    files += sorted(p for p in (BUILDER_DIR / "c").iterdir() if p.suffix in (".c", ".h"))
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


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


def ensure_fmu(name: str, out_dir: Path, modelica_dir: Path = MODELICA_DIR, fmi_version: int = 2) -> Path:
    """Path of an up-to-date FMI `fmi_version`.0 FMU for the class `name` in out_dir, building it when
    missing or stale."""
    class_name = resolve_class_name(name, modelica_dir)
    path = out_dir / f"{class_name.rsplit('.', 1)[-1]}.fmu"
    info = read_build_info(path)
    if not is_fresh(path, modelica_dir) or info.get("fmi_version", 2) != fmi_version:
        from .build import build_fmu

        build_fmu(class_name, out_dir, modelica_dir, fmi_version)
    return path


def require_current_fmu(path: Path, modelica_dir: Path = MODELICA_DIR) -> None:
    """Refuse a missing FMU, and an FMU this project built from sources that have changed since.

    An FMU without this project's build record (built by another tool) is accepted as it is.
    """
    path = Path(path)
    if path.is_dir():
        raise OSError(f"plant FMU {path} is a folder; expected an .fmu file (e.g. {DEFAULT_PLANT_FMU})")
    if not path.is_file():
        raise OSError(f"plant FMU {path} does not exist; build it with `make fmu`")
    info = read_build_info(path)
    if info is not None and info.get("source_digest") != source_digest(modelica_dir):
        raise OSError(
            f"{path} is stale: it was built from Modelica or builder sources that have changed since; "
            "rebuild it with `make fmu`"
        )
