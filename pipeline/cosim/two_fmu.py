"""The master's two-FMU mode: the plant FMU and the SNS controller FMU (python -m pipeline
build-controller) in closed loop, instead of the plant and the Python SNS.

The scheme is the Python master's (pipeline/cosim/master.py): at each communication point t_k the plant's
outputs y_k and the controller's motor voltages m_k are exchanged; the plant advances with m_k held and the
controller with y_k held. At t = 0 the controller is initialized with the plant's initial outputs as its
inputs, so that it starts at the network's steady state for them, as the Python SNS does. Both FMUs are
stepped through raw FMI 2.0 calls (plant.PlantBatch). The trajectories agree with the Python master's
within rounding (tests/cosim/test_two_fmu.py); this mode is how the closed loop that another tool runs from
the SSP package (pipeline/export/ssp) is checked.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fmu.freshness import read_build_info
from fmu.runtime import LoadedFmu
from pipeline.cosim.controller_fmu import SNS_STEP
from pipeline.cosim.master import TRAJECTORY_COLUMNS, ClosedLoop, Trajectories, record_sample
from pipeline.cosim.plant import PlantBatch
from pipeline.study.signals import PLANT_OUTPUTS, PLANT_TO_SNS, SNS_TO_PLANT, plant_to_sns

#: the controller's inputs (plant outputs of the same names) of the study's network, and its outputs (the
#: plant's inputs); a design with the vestibular channel reads the body angle too (plant_to_sns)
CONTROLLER_INPUTS = tuple(s.fmu_variable for s in PLANT_TO_SNS)
CONTROLLER_OUTPUTS = tuple(s.fmu_variable for s in SNS_TO_PLANT)


def check_controller_matches(controller_fmu: Path, loop: ClosedLoop) -> None:
    """Refuse a controller FMU built for another network than the loop's (design, wiring, gains)."""
    record = read_build_info(controller_fmu)
    if record is None or record.get("kind") != "sns_controller":
        raise ValueError(
            f"{controller_fmu} has no build record of an SNS controller (build it with "
            "python -m pipeline build-controller)"
        )
    built, wanted = record["design"], json.loads(json.dumps(loop.design.to_dict()))
    differences = sorted(k for k in set(built) | set(wanted) if built.get(k) != wanted.get(k))
    if differences:
        raise ValueError(
            f"{controller_fmu} was built for experiment {record['experiment']['name']!r} (reading "
            f"{record['experiment']['reading']!r}), whose design differs from this experiment's in "
            f"{differences}; build it for this experiment with python -m pipeline build-controller"
        )


class TwoFmuClosedLoop(ClosedLoop):
    """A ClosedLoop whose controller is the SNS controller FMU; same inputs, same outputs."""

    def __init__(self, fmu_path, controller_fmu, experiment, n_sets: int = 1):
        super().__init__(fmu_path, experiment, n_sets)
        if experiment.controller != "sns":
            self.close()
            raise ValueError(
                f"the two-FMU mode runs an SNS controller; experiment {experiment.name!r} is "
                f"{experiment.controller!r}"
            )
        try:
            check_controller_matches(Path(controller_fmu), self)
            self.controller_fmu = LoadedFmu(controller_fmu)
        except Exception:
            self.close()
            raise
        if self.controller_fmu.fmi_version != 2:
            self.close()
            raise ValueError(
                f"{controller_fmu} is an FMI {self.controller_fmu.fmi_version}.0 FMU; the master "
                "steps FMI 2.0 FMUs"
            )
        self.controller_inputs = tuple(s.fmu_variable for s in plant_to_sns(self.design))
        self._read = [PLANT_OUTPUTS.index(name) for name in self.controller_inputs]
        self.controllers = PlantBatch(
            self.controller_fmu, n_sets, self.controller_inputs, CONTROLLER_OUTPUTS, role="controller"
        )

    def run(self, free_parameters=None, plant_overrides=None, progress=None) -> Trajectories:
        """As ClosedLoop.run; `progress`, if given, is called with the simulated time reached (s)."""
        sim = self.experiment.simulation
        h_s = sim.communication_step_s
        n_steps = round(self.experiment.duration_s / h_s)
        n_rec = n_steps // sim.record_every + 1
        rec = {name: np.empty((self.n_sets, n_rec)) for name in TRAJECTORY_COLUMNS[1:]}
        state = self.start_run(free_parameters, plant_overrides)
        names = self.network.spec.free_parameter_names()
        y = state.y
        start = [
            {
                **dict(zip(names, map(float, state.free[i]), strict=True)),
                SNS_STEP: sim.sns_step_ms,
                **dict(zip(self.controller_inputs, map(float, y[i, self._read]), strict=True)),
            }
            for i in range(self.n_sets)
        ]
        motor = self.controllers.start(start, sim.fmu_tolerance)
        record_sample(rec, 0, y, motor)
        for k in range(n_steps):
            held = y[:, self._read]  # a copy: the plant's step overwrites y
            y = self.plant.step(k * h_s, h_s, motor)
            motor = self.controllers.step(k * h_s, h_s, held)
            if (k + 1) % sim.record_every == 0:
                record_sample(rec, (k + 1) // sim.record_every, y, motor)
                if progress is not None:
                    progress((k + 1) * h_s)
        failures = [
            c if c is not None and (p is None or c.time_s < p.time_s) else p
            for p, c in zip(self.plant.failures, self.controllers.failures, strict=True)
        ]
        time_s = np.arange(n_rec) * (sim.record_every * h_s)
        return Trajectories(time_s=time_s, data=rec, failures=failures)

    def close(self) -> None:
        controllers = getattr(self, "controllers", None)
        if controllers is not None:
            controllers.close()
        controller_fmu = getattr(self, "controller_fmu", None)
        if controller_fmu is not None:
            controller_fmu.close()
        super().close()
