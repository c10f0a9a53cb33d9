"""The initial unknowns' declared dependencies (issue 28, item 5), against what the FMUs do in
Initialization Mode: every Known there (inputs, parameters, exact states, and time in FMI 3.0) is perturbed
in turn, and the initial unknowns that change must be exactly the ones that declare it.

FMI 2.0 (ModelStructure/InitialUnknowns/Unknown@dependencies) and FMI 3.0 (InitialUnknown@dependencies):
the Knowns of Initialization Mode are the inputs, the variables with initial="exact" and the independent
variable. Without the declarations a master must assume the worst (OMSimulator reported an algebraic loop
between plant and controller at initialization); with them, the plant's outputs at initialization depend
on no input, so the loop with the controller (whose outputs there are the network's steady state for its
inputs) is not algebraic."""

from __future__ import annotations

import pytest

from fmu.description import is_initial_known
from fmu.runtime import LoadedFmu
from tests.fmu.helpers import get_values, set_values


@pytest.fixture(scope="module", params=["plant2", "plant3", "controller2", "controller3"])
def fmu(request, plant_fmus, controller_fmus):
    kind, version = request.param[:-1], int(request.param[-1])
    path = (plant_fmus if kind == "plant" else controller_fmus)[version]
    with LoadedFmu(path) as loaded:
        yield loaded


def _declared(fmu: LoadedFmu) -> dict[str, set[str]]:
    unknowns = fmu.description.initialUnknowns
    assert unknowns, "no initial unknowns"
    assert all(u.dependencies is not None for u in unknowns), "an initial unknown declares no dependencies"
    return {u.variable.name: {d.name for d in u.dependencies} for u in unknowns}


def _knowns(fmu: LoadedFmu) -> list:
    """The Knowns of Initialization Mode (fmu.description.is_initial_known, on fmpy's variables)."""
    knowns = []
    for v in fmu.description.modelVariables:
        initial = v.initial or ("exact" if v.causality == "parameter" else None)
        if v.causality in ("input", "independent") or initial == "exact":
            knowns.append(v)
    return knowns


#: operating points of Initialization Mode (Known values and a start time) where the dependencies show: at
#: rest (upright body, platform at zero) many of the plant's terms vanish, and whether a synapse of the
#: network conducts depends on the inputs
POINTS = {
    "plant": [
        (
            0.3,
            {
                "body.angle": 0.05,
                "body.angular_velocity": 0.1,
                "muscle_cw.internal_tension": 300.0,
                "muscle_ccw.internal_tension": 100.0,
                "motor_v_cw": -52.0,
                "motor_v_ccw": -57.0,
            },
        ),
        (  # against the ankle stop, both muscles above their tension cap
            0.3,
            {
                "body.angle": 0.15,
                "body.angular_velocity": 0.2,
                "muscle_cw.internal_tension": 2500.0,
                "muscle_ccw.internal_tension": 2400.0,
                "motor_v_cw": -40.0,
                "motor_v_ccw": -45.0,
            },
        ),
    ],
    # (these two cover what 80 points of a grid of angles and tensions show, measured)
    "controller": [
        (0.3, {"ankle_angle": a, "tension_cw": cw, "tension_ccw": ccw})
        for a, cw, ccw in [(0.03, 0.0, 1300.0), (-0.03, 1300.0, 0.0)]
    ],
}
#: the controller's declared dependencies that no steady state shows (on a grid of 5 angles x 4 x 4
#: tensions): the D gain path enters the motor neurons as a product with the derivative neurons D_x, which
#: rest when the inputs are constant; the Kt_hyp feedback and tension_cw do not move the CW half's motor
#: neuron at any steady state tried. The structure (test below) has them.
QUIET = {
    "motor_v_cw": {"Kd.I_tonic", "Kd_exc.E_s", "Kd_exc.g_max", "Kd_inh.g_max"},
    "motor_v_ccw": {"Kd.I_tonic", "Kd_exc.E_s", "Kd_exc.g_max", "Kd_inh.g_max"}
    | {"Kt_hyp.E_s", "Kt_hyp.g_max", "tension_cw"},
}


def _in_initialization(fmu: LoadedFmu, start_time: float, values: dict[str, float]):
    s = fmu.instantiate()
    if fmu.fmi_version == 2:
        s.setupExperiment(startTime=start_time)
        s.enterInitializationMode()
    else:
        s.enterInitializationMode(startTime=start_time)
    set_values(fmu, s, values)
    return s


def _observed(fmu: LoadedFmu, unknowns: list[str], start_time: float, values) -> dict[str, set[str]]:
    """Which Knowns each initial unknown changes with at the operating point (start_time, values),
    perturbing each Real Known in Initialization Mode (within its range) and, for time, initializing at
    another start time."""
    observed: dict[str, set[str]] = {u: set() for u in unknowns}
    s = _in_initialization(fmu, start_time, values)
    base = get_values(fmu, s, unknowns)
    for v in _knowns(fmu):
        if v.causality == "independent" or v.type not in ("Real", "Float64"):
            continue
        value = values.get(v.name, float(v.start))
        step = 1e-4 * max(abs(value), 1.0)
        high = float(v.max) if v.max is not None else float("inf")
        new = value + step if value + step <= high else value - step
        set_values(fmu, s, {v.name: new})
        changed = get_values(fmu, s, unknowns)
        set_values(fmu, s, {v.name: value})
        assert get_values(fmu, s, unknowns) == base  # restored
        for name, a, b in zip(unknowns, base, changed, strict=True):
            if a != b:
                observed[name].add(v.name)
    s.freeInstance()
    if any(v.causality == "independent" for v in fmu.description.modelVariables):
        s = _in_initialization(fmu, start_time + 0.25, values)
        later = get_values(fmu, s, unknowns)
        s.freeInstance()
        for name, a, b in zip(unknowns, base, later, strict=True):
            if a != b:
                observed[name].add("time")
    return observed


def test_every_initial_unknown_declares_its_dependencies_on_knowns_only(fmu):
    declared = _declared(fmu)
    knowns = {v.name for v in _knowns(fmu)}
    for name, deps in declared.items():
        assert deps <= knowns, f"{name} declares {sorted(deps - knowns)}, which are not Knowns"


def test_the_declared_dependencies_are_the_ones_the_fmu_has(fmu):
    declared = _declared(fmu)
    # Integer parameters (the muscles' sides) are not perturbed: their declared dependencies are left out
    integers = {v.name for v in _knowns(fmu) if v.type not in ("Real", "Float64")}
    kind = "plant" if fmu.description.modelName.endswith("BlockPerson") else "controller"
    observed: dict[str, set[str]] = {name: set() for name in declared}
    for start_time, values in POINTS[kind]:
        for name, deps in _observed(fmu, list(declared), start_time, values).items():
            assert deps <= declared[name], f"{name} changes with undeclared {sorted(deps - declared[name])}"
            observed[name] |= deps
    # and every declared dependency shows at one of the points (the controller's QUIET ones excepted)
    for name in declared:
        quiet = QUIET.get(name, set()) if kind == "controller" else set()
        assert quiet <= declared[name]
        assert observed[name] == declared[name] - integers - quiet, name
    # teeth: the declarations are neither empty nor all the Knowns everywhere
    assert any(declared.values())
    assert any(deps != {v.name for v in _knowns(fmu)} for deps in declared.values())


def test_at_initialization_the_plants_outputs_depend_on_no_input_and_the_controllers_on_its_inputs(fmu):
    """So the plant-controller loop is not algebraic at initialization: the plant's outputs there are
    functions of its states, parameters and time; the controller's are its steady state for its inputs."""
    declared = _declared(fmu)
    inputs = set(fmu.names("input"))
    outputs = fmu.names("output")
    if fmu.description.modelName.endswith("BlockPerson"):
        assert all(not (declared[o] & inputs) for o in outputs)
        # a state derivative does depend on the motor voltages
        assert any(declared[d] & inputs for d in declared if d.startswith("der("))
    else:
        assert all(declared[o] >= inputs for o in outputs)
        assert all("sns_step" not in declared[o] for o in outputs)  # the steady state has no step


def test_the_known_rule_of_the_builder_is_the_standards():
    from fmu.layout import Variable

    def var(causality, initial, kind="parameter"):
        return Variable(0, "v", kind, 0, "Real", causality, "fixed", initial)

    assert is_initial_known(var("parameter", None)) and is_initial_known(var("parameter", "exact"))
    assert is_initial_known(var("input", None)) and is_initial_known(var("independent", None, "time"))
    assert is_initial_known(var("local", "exact", "state"))
    assert not is_initial_known(var("local", "approx", "discrete_state"))
    assert not is_initial_known(var("calculatedParameter", "calculated", "calculated"))
    assert not is_initial_known(var("output", "calculated", "algebraic"))


def test_the_controllers_declared_dependencies_are_its_networks_paths_to_the_motor_neurons(
    controller_fmus, plant_fmu
):
    """An independent derivation from the network's graph: the initial voltage of a motor neuron (the
    steady state) depends on a neuron's field if that neuron reaches the motor neuron through synapses, on
    a synapse's field if its postsynaptic neuron does, and on an input if a neuron it feeds does. At the
    tested steady states some of these terms vanish (the derivative neurons D_x rest when the inputs are
    constant, so the products through them are zero), which is why this is checked on the structure."""
    from pipeline.cosim.master import ClosedLoop
    from pipeline.study.experiment import load_experiment
    from pipeline.study.signals import PLANT_OUTPUTS, SNS_TO_PLANT

    with ClosedLoop(plant_fmu, load_experiment("fsa")) as loop:
        spec, a = loop.network.spec, loop.input_map.A
    feeds: dict[str, set[str]] = {}
    for syn in spec.synapses:
        feeds.setdefault(syn.post, set()).add(syn.pre)

    def upstream(neuron: str) -> set[str]:
        seen, todo = {neuron}, [neuron]
        while todo:
            for pre in feeds.get(todo.pop(), ()):
                if pre not in seen:
                    seen.add(pre)
                    todo.append(pre)
        return seen

    for version, path in controller_fmus.items():
        with LoadedFmu(path) as fmu:
            declared = _declared(fmu)
            for s in SNS_TO_PLANT:
                reach = upstream(spec.outputs[s.sns_side])
                expected = set()
                for p in spec.free_parameters():
                    posts = {m.split("->")[1] if "->" in m else m for m in p.members}
                    if posts & reach:
                        expected.add(p.name)
                for name in fmu.names("input"):
                    column = a[:, PLANT_OUTPUTS.index(name)]
                    if any(spec.inputs[k] in reach for k in range(len(spec.inputs)) if column[k]):
                        expected.add(name)
                assert declared[s.fmu_variable] == expected, (version, s.fmu_variable)
