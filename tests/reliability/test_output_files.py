"""No command writes over a file it was not told to replace: every command that writes a named file
refuses an existing one without --force, before any work, naming it; every command that writes a folder
holds it as an OutputFolder (tests/reliability/test_output_folders.py), so a user's folder is refused."""

from __future__ import annotations

import json

import pytest

from analysis.__main__ import main as analysis_main
from fmu.__main__ import main as fmu_main
from pipeline.cli import main as pipeline_main

USER_TEXT = "a user's file, not to be lost\n"


def cases(tmp_path, plant_fmu) -> dict:
    """Each command that writes a named file: (entry point, arguments, the file it would write)."""
    run = tmp_path / "run"
    run.mkdir()
    inputs = tmp_path / "currents.csv"
    inputs.write_text("time_ms\n0\n")
    controller = tmp_path / "controllers"
    fmus = tmp_path / "fmus"
    file = tmp_path.joinpath
    return {
        "export-ssp": (pipeline_main, ["export-ssp", "--fmu", str(plant_fmu), "--out"], file("X.ssp")),
        "build-controller": (
            pipeline_main,
            ["build-controller", "--plant", str(plant_fmu), "--out", str(controller)],
            controller / "SNSController.fmu",
        ),
        "animate": (pipeline_main, ["animate", str(run), "--out"], file("run.mp4")),
        "network --export": (pipeline_main, ["network", "--export"], file("net.json")),
        "network --diagram": (pipeline_main, ["network", "--diagram"], file("net.svg")),
        "network --simulate": (
            pipeline_main,
            ["network", "--simulate", "--input", str(inputs), "--out"],
            file("voltages.csv"),
        ),
        "makefile": (pipeline_main, ["makefile", "--out"], file("steps.mk")),
        "bench": (analysis_main, ["bench", "--out"], file("results.json")),
        "report --results": (
            analysis_main,
            ["report", "--run-dir", str(run), "--out", str(tmp_path / "report"), "--results"],
            file("results.json"),
        ),
        "fmu build": (
            fmu_main,
            ["build", "--model", "BlockPerson", "--out", str(fmus)],
            fmus / "BlockPerson.fmu",
        ),
        "fmu accuracy": (fmu_main, ["accuracy", str(plant_fmu), "--out"], file("accuracy.json")),
        # writes two named files into its folder, each refused like any named file
        "fmu crosscheck-opensim": (
            fmu_main,
            ["crosscheck-opensim", "--fmu", str(plant_fmu), "--out", str(tmp_path / "crosscheck")],
            tmp_path / "crosscheck" / "crosscheck-opensim.json",
        ),
    }


NAMES = [
    "export-ssp", "build-controller", "animate", "network --export", "network --diagram",
    "network --simulate", "makefile", "bench", "report --results", "fmu build", "fmu accuracy",
    "fmu crosscheck-opensim",
]  # fmt: skip


@pytest.mark.parametrize("name", NAMES)
def test_an_existing_file_is_refused_without_force_and_kept(plant_fmu, tmp_path, capsys, name):
    entry, args, target = cases(tmp_path, plant_fmu)[name]
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(USER_TEXT)
    if args[-1] in ("--out", "--export", "--diagram", "--results"):
        args = [*args, str(target)]
    assert entry(args) == 2
    assert f"{target} exists; pass --force to replace it" in capsys.readouterr().err
    assert target.read_text() == USER_TEXT


def test_the_cases_name_every_command_that_writes_a_named_file(plant_fmu, tmp_path):
    assert sorted(cases(tmp_path, plant_fmu)) == sorted(NAMES)


def test_force_replaces_the_file_it_names(tmp_path, capsys):
    target = tmp_path / "net.json"
    target.write_text(USER_TEXT)
    assert pipeline_main(["network", "--export", str(target), "--force"]) == 0
    assert json.loads(target.read_text())["neurons"]


@pytest.mark.parametrize(
    ("entry", "command", "product"),
    [
        (analysis_main, ["report", "--run-dir", "RUN", "--results", "R.json"], "index.html"),
        (pipeline_main, ["compare-optimizers", "--profile", "quick", "--fmu", "PLANT"], "comparison.json"),
    ],
)
def test_a_users_folder_is_refused_by_the_folder_commands_even_with_force(
    plant_fmu, tmp_path, capsys, entry, command, product
):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / product).write_text(USER_TEXT)
    args = [str(tmp_path / a) if a in ("RUN", "R.json") else a for a in command]
    args = [str(plant_fmu) if a == "PLANT" else a for a in args]
    assert entry([*args, "--out", str(folder), "--force"]) == 2
    assert f"is not empty ({product}) and was not written by this tool" in capsys.readouterr().err
    assert (folder / product).read_text() == USER_TEXT
