"""Helpers shared by the co-simulation tests."""

from __future__ import annotations

import math

from pipeline.cosim.experiment import Experiment, experiment_from_dict


def short_experiment(duration: float = 6.0, controller: str = "sns", **simulation) -> Experiment:
    """The default experiment shortened to `duration` s (cost window inside it), with other steps."""
    return experiment_from_dict(
        {
            "experiment": {"controller": controller, "duration_s": duration},
            "cost": {"window_end_s": duration, "window_start_s": min(math.pi, duration / 2)},
            "simulation": simulation,
        },
        "test",
        "<test>",
    )
