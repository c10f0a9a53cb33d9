"""The SNS controller FMU (pipeline/cosim/controller_fmu.py): its interface, and every neuron against the
Python SNS.

The reference is the network's numpy path (pipeline.sns.network.CompiledNetwork.step, the Python master's),
fed the same plant signals as the FMU: signals recorded from a closed-loop run of the Python master."""

from __future__ import annotations

import ctypes
import hashlib
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu.check import check_fmus
from fmu.freshness import read_build_info
from fmu.runtime import LoadedFmu, MessageLog
from pipeline.cosim.controller_fmu import FREE_PARAMETER_RANGES, SNS_STEP, VOLTAGE_SUFFIX
from pipeline.cosim.master import ClosedLoop
from pipeline.cosim.two_fmu import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from pipeline.study.experiment import load_experiment, shortened
from pipeline.study.signals import PLANT_OUTPUTS, input_map
from tests.fmu.helpers import expect_error, get_values, initialize, set_values

#: the FMU and numpy evaluate the same equations in another order: rounding, far below this
NEURON_TOL_MV = 1e-9
REPO = Path(__file__).resolve().parents[2]


def test_both_versions_validate_and_export_fmi_functions_only(controller_fmus, capsys):
    assert check_fmus(list(controller_fmus.values()))
    assert capsys.readouterr().out.count("valid, exports") == 2


@pytest.mark.parametrize("version", [2, 3])
def test_the_interface_has_units_ranges_and_descriptions(controllers, version):
    fmu = controllers[version]
    d = fmu.description
    assert d.modelExchange is None and d.coSimulation is not None
    assert d.coSimulation.canGetAndSetFMUstate and d.coSimulation.canSerializeFMUstate
    assert fmu.names("input") == list(CONTROLLER_INPUTS)
    assert fmu.names("output") == list(CONTROLLER_OUTPUTS)
    units = {n: fmu.variables[n].unit for n in (*CONTROLLER_INPUTS, *CONTROLLER_OUTPUTS)}
    assert units == {
        "ankle_angle": "rad",
        "tension_cw": "N",
        "tension_ccw": "N",
        "motor_v_cw": "mV",
        "motor_v_ccw": "mV",
    }
    with ClosedLoop(REPO / "build/fmu/BlockPerson.fmu", load_experiment("fsa")) as loop:
        spec, n_neurons = loop.network.spec, loop.network.n_neurons
    free = spec.free_parameters()
    parameters = fmu.names("parameter")
    assert parameters == [*(p.name for p in free), SNS_STEP]
    assert len(free) == 17
    for p in free:
        v = fmu.variables[p.name]
        assert v.unit == p.unit and v.description and v.variability in ("fixed", "tunable")
        assert (float(v.min), float(v.max)) == FREE_PARAMETER_RANGES[p.name]
        assert float(v.start) == p.default
    steps = load_experiment("fsa").simulation
    assert fmu.variables[SNS_STEP].unit == "ms" and float(fmu.variables[SNS_STEP].start) == steps.sns_step_ms
    voltages = [n for n in fmu.names("local") if n.endswith(VOLTAGE_SUFFIX)]
    assert voltages == [n.name + VOLTAGE_SUFFIX for n in spec.neurons] and len(voltages) == n_neurons
    assert all(fmu.variables[n].variability == "discrete" and fmu.variables[n].unit == "mV" for n in voltages)
    assert float(d.defaultExperiment.stepSize) == steps.communication_step_ms / 1000.0


def test_the_build_records_the_experiment_its_reading_and_design(controller_fmu, plant_fmu):
    record = read_build_info(controller_fmu)
    experiment = load_experiment("fsa")
    with ClosedLoop(plant_fmu, experiment) as loop:
        design = json.loads(json.dumps(loop.design.to_dict()))
        t_max = loop.t_max
    assert record["kind"] == "sns_controller"
    assert record["experiment"]["name"] == "fsa" and record["reading"]["name"] == experiment.reading
    assert record["design"] == design and record["t_max_N"] == t_max
    assert record["plant_fmu_guid"] == LoadedFmu(plant_fmu).guid
    with zipfile.ZipFile(controller_fmu) as archive:
        assert "documentation/index.html" in archive.namelist()


def _recorded_plant_signals(plant_fmu, free, steps):
    """Plant outputs at every communication step of a 3 s closed-loop run of the Python master."""
    x = shortened(load_experiment("fsa"), 3.0, **steps)
    x = shortened(x, 3.0, record_interval_ms=x.simulation.communication_step_ms)
    with ClosedLoop(plant_fmu, x) as loop:
        run = loop.run(free).run(0)
        network, design, params = loop.network, loop.design, loop.network.parameters(free)
    y = np.zeros((len(run["time_s"]), len(PLANT_OUTPUTS)))
    y[:, 0] = np.radians(run["ankle_angle_deg"])
    y[:, 1], y[:, 2] = run["tension_cw_N"], run["tension_ccw_N"]
    return x, y, network, design, params


def _python_voltages(x, y, network, design, params):
    """The network's voltages at every communication point, stepped by the numpy path from the signals y."""
    sim = x.simulation
    currents = input_map(design).currents(y)
    V = network.initial_state(params, I_app=currents[:1])
    out = [V[0]]
    for k in range(len(y) - 1):
        for _ in range(sim.sns_substeps):
            V = network.step(V, currents[k : k + 1], params, dt=sim.communication_step_ms / sim.sns_substeps)
        out.append(V[0])
    return np.array(out)


def _fmu_voltages(fmu, x, y, free, network):
    """The controller FMU's voltages at every communication point, fed the signals y."""
    sim = x.simulation
    names = [n.name + VOLTAGE_SUFFIX for n in network.spec.neurons]
    free_names = network.spec.free_parameter_names()
    s = fmu.instantiate()
    set_values(fmu, s, {**dict(zip(free_names, free, strict=True)), SNS_STEP: sim.sns_step_ms})
    inputs = y[:, [PLANT_OUTPUTS.index(n) for n in CONTROLLER_INPUTS]]
    set_values(fmu, s, dict(zip(CONTROLLER_INPUTS, inputs[0], strict=True)))
    initialize(fmu, s)
    out = [get_values(fmu, s, names)]
    h = sim.communication_step_ms / 1000.0
    for k in range(len(y) - 1):
        set_values(fmu, s, dict(zip(CONTROLLER_INPUTS, inputs[k], strict=True)))
        s.doStep(k * h, h)
        out.append(get_values(fmu, s, names))
    motor = get_values(fmu, s, list(CONTROLLER_OUTPUTS))
    s.terminate()
    s.freeInstance()
    return np.array(out), motor


@pytest.mark.parametrize("design", ["FSA", "PSO"])
@pytest.mark.parametrize(
    "steps", [{}, {"communication_step_ms": 2.0, "sns_step_ms": 0.5}], ids=["1ms", "2ms"]
)
def test_every_neuron_follows_the_python_sns_on_recorded_plant_signals(
    plant_fmu, controllers, study_designs, design, steps
):
    free = study_designs[design]
    x, y, network, design_, params = _recorded_plant_signals(plant_fmu, free, steps)
    expected = _python_voltages(x, y, network, design_, params)
    assert np.ptp(expected, axis=0).max() > 1.0  # the network moves: the comparison has teeth
    results = {v: _fmu_voltages(controllers[v], x, y, free, network) for v in (2, 3)}
    got, motor = results[2]
    np.testing.assert_allclose(got, expected, rtol=0, atol=NEURON_TOL_MV)
    # the outputs are the FMU's own motor neurons (numpy and the FMU differ by rounding, NEURON_TOL_MV)
    outputs = network.outputs(got[-1:])
    assert motor == [outputs["motor_cw"][0], outputs["motor_ccw"][0]]
    # FMI 3.0 runs the same core on the same generated code: bit for bit
    np.testing.assert_array_equal(results[3][0], got)


@pytest.mark.parametrize("version", [2, 3])
def test_initialization_puts_the_network_at_its_steady_state_for_the_inputs_given_then(
    plant_fmu, controllers, version
):
    fmu = controllers[version]
    with ClosedLoop(plant_fmu, load_experiment("fsa")) as loop:
        network, design = loop.network, loop.design
    names = [n.name + VOLTAGE_SUFFIX for n in network.spec.neurons]
    s = fmu.instantiate()
    if version == 2:
        s.setupExperiment()
        s.enterInitializationMode()
    else:
        s.enterInitializationMode()
    for angle, tension in [(0.0, 0.0), (0.03, 400.0), (-0.05, 0.0)]:
        set_values(fmu, s, {"ankle_angle": angle, "tension_cw": tension, "tension_ccw": 0.0})
        y = np.zeros((1, len(PLANT_OUTPUTS)))
        y[0, :2] = angle, tension
        expected = network.steady_state(input_map(design).currents(y))[0]
        np.testing.assert_allclose(get_values(fmu, s, names), expected, rtol=0, atol=NEURON_TOL_MV)
        motor = get_values(fmu, s, list(CONTROLLER_OUTPUTS))
        assert motor == [expected[network.index("Sum_ccw")], expected[network.index("Sum_cw")]]
    s.exitInitializationMode()
    np.testing.assert_allclose(get_values(fmu, s, names), expected, rtol=0, atol=NEURON_TOL_MV)
    s.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_a_step_that_is_not_a_whole_number_of_sns_steps_ends_with_a_partial_sns_step(controllers, version):
    """1 ms at sns_step = 0.3 ms: three sub-steps of 0.3 ms and a partial one of 0.1 ms, the same as a
    0.9 ms step (three whole sub-steps) followed by a 0.1 ms step (one partial sub-step); the values against
    the Python SNS are checked in test_residual_steps.py."""
    fmu = controllers[version]
    names = ["Sum_ccw.V", "Kp.V", "motor_v_cw"]
    runs = []
    for steps in [[0.001], [0.0009, 0.0001]]:
        s = fmu.instantiate()
        set_values(fmu, s, {SNS_STEP: 0.3})
        initialize(fmu, s)
        set_values(fmu, s, {"ankle_angle": 0.03, "tension_cw": 400.0})
        before = get_values(fmu, s, names)
        t = 0.0
        for h in steps:
            s.doStep(t, h)  # taken: fmpy raises on a discard
            t += h
        runs.append(get_values(fmu, s, names))
        assert runs[-1] != before
        s.freeInstance()
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-12)


def test_out_of_range_parameters_are_refused(controllers):
    fmu = controllers[2]
    for name, value in [("Kp_exc.g_max", -1.0), ("Kt.I_tonic", 1e3), (SNS_STEP, 0.0)]:
        s = fmu.instantiate()
        expect_error(
            lambda s=s, n=name, v=value: set_values(fmu, s, {n: v}), s.message_log, "outside its range"
        )
        assert name in s.message_log.last("ERROR")
        s.freeInstance()


def test_a_model_exchange_instance_is_refused_with_the_reason(controllers):
    fmu = controllers[2]
    s = fmu.instantiate()
    log = MessageLog()
    instantiate = s.dll.fmi2Instantiate
    instantiate.restype = ctypes.c_void_p
    component = instantiate(b"me", 0, fmu.guid.encode(), b"", ctypes.byref(log.callbacks), 0, 0)
    assert component is None
    assert "has no model-exchange interface" in log.last("ERROR")
    s.freeInstance()


def _build_controller(params, plant_fmu, *options: str) -> subprocess.CompletedProcess:
    """`python -m pipeline build-controller --params PARAMS --plant PLANT OPTIONS...`, output captured."""
    command = [sys.executable, "-m", "pipeline", "build-controller", "--params", str(params)]
    return subprocess.run(
        [*command, "--plant", str(plant_fmu), *options], cwd=REPO, capture_output=True, text=True
    )


def test_build_controller_refuses_parameters_outside_the_fmu_ranges(tmp_path, plant_fmu):
    with ClosedLoop(plant_fmu, load_experiment("fsa")) as loop:
        names = loop.network.spec.free_parameter_names()
        values = dict(zip(names, map(float, loop.network.spec.free_parameter_defaults()), strict=True))
    values["Kd_exc.g_max"] = 5000.0
    params = tmp_path / "params.json"
    params.write_text(json.dumps(values))
    result = _build_controller(params, plant_fmu, "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    # the file is refused as it is read, against the ranges the FMU declares too
    assert "Kd_exc.g_max = 5000.0 is outside its physiological range [0, 500] uS" in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_params_file_gives_the_start_values_and_is_recorded(tmp_path, plant_fmu):
    from pipeline.study.balance import STUDY_PSO

    params = tmp_path / "best_params.json"
    params.write_text(json.dumps(dict(STUDY_PSO)))
    result = _build_controller(params, plant_fmu, "--fmi", "3", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    with LoadedFmu(tmp_path / "SNSController.fmu") as fmu:
        assert fmu.fmi_version == 3
        assert {name: fmu.start_value(name) for name in STUDY_PSO} == dict(STUDY_PSO)
    record = read_build_info(tmp_path / "SNSController.fmu")
    # by its name and content, not its folder (a reproducible build, test_reproducible_build.py)
    digest = hashlib.sha256(params.read_bytes()).hexdigest()
    assert record["params_file"] == {"file": "best_params.json", "sha256": digest}
    assert record["free_parameters"] == dict(STUDY_PSO)


def test_a_c_program_steps_the_controller_cleanly_under_valgrind(controller_fmu, tmp_path):
    """Our C importer (no Python) runs the binary under valgrind memcheck and gets fmpy's values (the inputs
    are set before initialization only, so the network stays at its steady state for them)."""
    from fmpy import simulate_fmu

    from fmu.compile import HEADER_DIR

    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail(
            "valgrind is not installed; this check needs it (Debian/Ubuntu: apt-get install valgrind)"
        )
    driver = tmp_path / "fmu_driver"
    subprocess.run(
        ["gcc", "-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L", f"-I{HEADER_DIR}"]
        + [str(REPO / "tests" / "c" / "fmu_driver.c"), "-o", str(driver), "-ldl"],
        check=True,
    )
    with zipfile.ZipFile(controller_fmu) as archive:
        library = Path(archive.extract("binaries/linux64/SNSController.so", tmp_path))
    fmu = LoadedFmu(controller_fmu)
    inputs = {"ankle_angle": 0.05, "tension_cw": 300.0, "Kp.I_tonic": 10.0}
    names = ["motor_v_cw", "motor_v_ccw", "KdE_ccw.V"]
    result = subprocess.run(
        [
            valgrind,
            "--error-exitcode=1",
            "--leak-check=full",
            "--errors-for-leak-kinds=definite",
            str(driver),
            str(library),
            fmu.guid,
            "0.5",
            "0.01",
        ]
        + [",".join(str(fmu.vr[n]) for n in names), *(f"{fmu.vr[n]}={v}" for n, v in inputs.items())],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    assert "ERROR SUMMARY: 0 errors" in result.stderr, result.stderr  # definite leaks count as errors
    rows = np.array([[float(v) for v in line.split(",")] for line in result.stdout.splitlines()])
    expected = simulate_fmu(
        str(controller_fmu), stop_time=0.5, output_interval=0.01, output=names, start_values=inputs
    )
    assert rows.shape == (len(expected), 1 + len(names))
    for i, name in enumerate(names):
        np.testing.assert_allclose(rows[:, i + 1], expected[name], rtol=1e-12, atol=1e-12, err_msg=name)
    assert rows[0, 1] > -59.0  # the forward lean set before initialization drives the calf's motor neuron
    fmu.close()
