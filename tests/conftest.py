"""Shared fixtures: FMUs built from the current sources (rebuilt only when stale)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmu.freshness import ensure_fmu

REPO = Path(__file__).resolve().parent.parent
BUILD = REPO / "build"
PLANTS = ("BlockPerson", "BlockPersonDrivenPlatform")
EXAMPLES = ("PassiveFall", "PlatformOscillationMusclesOff", "CoactivationHold", "IsometricMuscle")


@pytest.fixture(scope="session")
def plant_fmu() -> Path:
    """The study's plant FMU (sinusoidal platform)."""
    return ensure_fmu("BlockPerson", BUILD / "fmu")


@pytest.fixture(scope="session")
def driven_plant_fmu() -> Path:
    """The plant FMU whose platform angle and velocity are inputs."""
    return ensure_fmu("BlockPersonDrivenPlatform", BUILD / "fmu")


@pytest.fixture(scope="session")
def example_fmus() -> dict[str, Path]:
    """FMUs of the library's example models, by short name."""
    return {name: ensure_fmu(name, BUILD / "fmu" / "examples") for name in EXAMPLES}
