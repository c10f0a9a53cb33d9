"""Shared fixtures: FMUs built from the current sources (rebuilt only when stale)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmu.build import ensure_fmu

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
def plant_fmus(plant_fmu) -> dict[int, Path]:
    """The study's plant FMU of each FMI version, by version."""
    return {2: plant_fmu, 3: ensure_fmu("BlockPerson", BUILD / "fmu" / "fmi3", fmi_version=3)}


@pytest.fixture(scope="session")
def driven_plant_fmus(driven_plant_fmu) -> dict[int, Path]:
    """The driven-platform plant FMU of each FMI version, by version."""
    return {
        2: driven_plant_fmu,
        3: ensure_fmu("BlockPersonDrivenPlatform", BUILD / "fmu" / "fmi3", fmi_version=3),
    }


@pytest.fixture(scope="session")
def controller_fmus(plant_fmu, tmp_path_factory) -> dict[int, Path]:
    """The SNS controller FMU of the fsa experiment (default reading) of each FMI version, by version."""
    from pipeline.cosim.controller_fmu import build_controller_fmu
    from pipeline.study.experiment import load_experiment

    out = tmp_path_factory.mktemp("controller")
    experiment = load_experiment("fsa")
    return {
        v: build_controller_fmu(experiment, out / f"fmi{v}", plant_fmu, fmi_version=v).path for v in (2, 3)
    }


@pytest.fixture(scope="session")
def controller_fmu(controller_fmus) -> Path:
    """The FMI 2.0 SNS controller FMU of the fsa experiment."""
    return controller_fmus[2]


@pytest.fixture(scope="session")
def study_designs():
    """The FSA design and the study's published PSO optimum (Tables 1-2), free-parameter vectors by name."""
    from pipeline.study.balance import STUDY_PSO, build_balance_network
    from pipeline.study.experiment import load_experiment

    spec = build_balance_network(load_experiment("fsa").balance_design())
    return {"FSA": spec.free_parameter_defaults(), "PSO": spec.free_parameter_vector(STUDY_PSO)}


@pytest.fixture(scope="session")
def python_master_60s(plant_fmu, study_designs):
    """The Python master's 60 s fsa trials of the FSA and PSO designs (one batch): {design: run columns}."""
    from pipeline.cosim.master import ClosedLoop
    from pipeline.study.experiment import load_experiment

    with ClosedLoop(plant_fmu, load_experiment("fsa"), len(study_designs)) as loop:
        result = loop.run(np.array(list(study_designs.values())))
    assert not any(result.failures)
    return {name: result.run(i) for i, name in enumerate(study_designs)}


@pytest.fixture(scope="session")
def example_fmus() -> dict[str, Path]:
    """FMUs of the library's example models, by short name."""
    return {name: ensure_fmu(name, BUILD / "fmu" / "examples") for name in EXAMPLES}


@pytest.fixture()
def tiny_profile(tmp_path):
    """A 4-particle, 2-epoch profile on a 4 s experiment: the optimizer and cluster tests' workload."""
    experiment = tmp_path / "tiny.toml"
    experiment.write_text(
        '[experiment]\ncontroller = "sns"\nduration_s = 4.0\n'
        "[cost]\nwindow_start_s = 1.0\nwindow_end_s = 4.0\n"
    )
    profile = tmp_path / "tiny_profile.toml"
    profile.write_text(
        f'[optimize]\nexperiment = "{experiment}"\ncost = "study"\nbackend = "fmu"\n'
        '[pso]\nvariant = "study"\nparticles = 4\nepochs = 2\nseed = 3\n'
    )
    return profile


@pytest.fixture()
def compiled_tiny_profile(tiny_profile):
    """tiny_profile on the compiled evaluation path: the same workload, a fraction of the time."""
    tiny_profile.write_text(tiny_profile.read_text().replace('backend = "fmu"', 'backend = "compiled"'))
    return tiny_profile


#: the replication's smallest sizes (replication_profile)
TINY_REPLICATION = """
[replication]
seeds = 2
morris_trajectories = 2
sobol_samples = 4
sobol_factors = 2
search_samples = 4
search_combinations = 1
search_particles = 2
search_epochs = 1
landscape_combinations = 1
"""


@pytest.fixture()
def replication_profile(tmp_path):
    """A 16 s experiment at the search steps (a cost window of two platform cycles, the fewest the erratic
    measure reads), a 4 x 1 swarm and the smallest replication sizes: the replication commands' workload."""
    experiment = tmp_path / "short.toml"
    experiment.write_text(
        '[experiment]\ncontroller = "sns"\nduration_s = 16.0\n[cost]\nwindow_start_s = '
        "3.0\nwindow_end_s = 16.0\n"
    )
    path = tmp_path / "tiny.toml"
    path.write_text(
        f'[optimize]\nexperiment = "{experiment}"\nbackend = "compiled"\ncommunication_step_ms = 2.0\n'
        "sns_step_ms = 1.0\n[pso]\nparticles = 4\nepochs = 1\nseed = 3\n" + TINY_REPLICATION
    )
    return path
