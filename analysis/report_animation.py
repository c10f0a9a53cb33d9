"""The report's animation: passive, FSA, PSO and the replication's runs side by side in the HTML/JS player
(pipeline.animate.player), with the platform and body angles under each and one clock for all."""

from __future__ import annotations

from pathlib import Path

from pipeline.animate.movie import Trajectory, scene_for
from pipeline.animate.player import player_html

RUNS = {
    "runs/passive": "no neural drive",
    "runs/fsa": "FSA (Hilts) design",
    "runs/pso": "FSA + PSO (ours)",
    "replication/runs/study_hilts": "replication: the study's Hilts values",
    "replication/runs/study_pso": "replication: the study's PSO values",
    "replication/runs/our_pso": "replication: our PSO",
}


class AnimationMissing(ValueError):
    """A run the player shows has no trajectory."""


def section(run_dir: Path, fmu: Path) -> str:
    """The HTML of the animation section; the scene's dimensions come from the plant FMU `fmu` with the FSA
    run's plant values."""
    runs = {}
    for folder, label in RUNS.items():
        path = run_dir / folder / "trajectory.csv"
        if not path.is_file():
            raise AnimationMissing(f"{path} is missing; run the pipeline step that writes it first")
        runs[label] = Trajectory.read(path)
    scene = scene_for(run_dir / "runs" / "fsa", fmu)
    return "\n".join(
        [
            "<h2>The body on its platform</h2>",
            "<p>Every run re-simulated at the simulation steps, played in real time or slow motion; the "
            "slider scrubs. <code>python -m pipeline animate RUN_DIR --out run.mp4|run.gif|run.html</code> "
            "writes any run as a movie.</p>",
            player_html(runs, scene),
        ]
    )
