"""The SSP package (python -m pipeline export-ssp): its contents against fmpy's SSP 1.0 schemas and against
best_params.json, and fmpy's SSP master (an independent implementation) running it against our Python master.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
import zipfile
from xml.dom import minidom

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd, read_ssv, validate_tree
from lxml import etree

from fmu.freshness import read_build_info
from fmu.runtime import LoadedFmu
from fmu.units import parse_unit
from pipeline.cli import main
from pipeline.export.ssp.fmpy_master import design_parameters, first_step_disturbance, run_fmpy, validate_ssd
from pipeline.export.ssp.package import ANNOTATION_TYPE, NS
from pipeline.study.balance import STUDY_PSO, build_balance_network
from pipeline.study.experiment import load_experiment
from pipeline.study.readings import PLANT_PARAMETERS, get_reading
from pipeline.study.signals import PLANT_TO_SNS, SNS_TO_PLANT

ANGLE_TOL_DEG = 1e-6
TENSION_TOL_N = 1e-3
#: fmpy's master is checked on a package of the first reconstruction. Its zero first step (docs/ssp.md) also
#: nudges the body, and under the default reading the loop carries that nudge: the Hilts values' erratic run
#: ends up to 0.058 deg away, the study's PSO values' tensions 1.01e-3 N (measured). There the two-FMU mode
#: (tests/cosim/test_two_fmu.py) holds the tolerances.
FMPY_READING = "reconstruction_v1"
DESIGNS = ("FSA", "PSO_study", "PSO_coactivation")


def _params_file(folder, values: dict, cost: str):
    folder.mkdir()
    (folder / "best_params.json").write_text(json.dumps(values))
    (folder / "result.json").write_text(json.dumps({"profile": {"cost": cost}}))
    return folder / "best_params.json"


@pytest.fixture(scope="module")
def coactivation_values():
    values = dict(STUDY_PSO)
    values["Kt.I_tonic"] = 0.123456789  # a value that must arrive unrounded
    return values


@pytest.fixture(scope="module")
def package(plant_fmu, tmp_path_factory, coactivation_values):
    out = tmp_path_factory.mktemp("ssp")
    study = _params_file(out / "opt", dict(STUDY_PSO), "study")
    coactivation = _params_file(out / "opt_coactivation", coactivation_values, "coactivation")
    ssp = out / "BalanceStudy.ssp"
    args = ["export-ssp", "--params", str(study), "--params", str(coactivation), "--fmu", str(plant_fmu)]
    assert main([*args, "--out", str(ssp)]) == 0
    return ssp


def _read(ssp, name) -> ET.Element:
    with zipfile.ZipFile(ssp) as archive:
        return ET.fromstring(archive.read(name))


def test_the_package_holds_both_fmus_and_a_parameter_set_per_design(package):
    with zipfile.ZipFile(package) as archive:
        names = set(archive.namelist())
    assert names == {
        "SystemStructure.ssd",
        "PSO_study.ssd",
        "PSO_coactivation.ssd",
        "resources/BlockPerson.fmu",
        "resources/SNSController.fmu",
        "resources/plant.ssv",
        *(f"resources/{d}.ssv" for d in DESIGNS),
    }


def test_every_ssd_and_ssv_validates_against_fmpys_schemas(package, tmp_path):
    ssd = read_ssd(str(package), validate=True)
    assert [c.name for c in ssd.system.elements] == ["plant", "controller"]
    for ssd_name in ("SystemStructure.ssd", "PSO_study.ssd", "PSO_coactivation.ssd"):
        validate_ssd(package, ssd_name)
    for ssv in ("plant", *DESIGNS):
        assert read_ssv(str(package), resource=f"resources/{ssv}.ssv", validate=True).name == ssv
    # the validation has teeth: an SSD whose connection lacks its end connector is refused
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(package) as source, zipfile.ZipFile(broken, "w") as target:
        for name in source.namelist():
            data = source.read(name)
            if name == "SystemStructure.ssd":
                data = data.replace(b'endConnector="motor_v_cw"', b"", 1)
            target.writestr(name, data)
    with pytest.raises(Exception, match="Failed to validate"):
        read_ssd(str(broken), validate=True)


def _first_child(node, tag):
    return next((c for c in node.childNodes if c.nodeType == c.ELEMENT_NODE and c.tagName == tag), None)


def _omsimulator_reading(data: bytes) -> dict:
    """What OMSimulator 3.0's SSD import (Model::importFromSnapshot, getSystemType; pugixml, which matches
    prefixed names and knows no namespaces) reads of the system: it refuses any root child but the system,
    the units, the enumerations and the default experiment, and takes the system's type from the first
    ssc:Annotation of the system's ssd:Annotations when that one is of type org.openmodelica."""
    root = minidom.parseString(data).documentElement
    allowed = {"ssd:System", "ssd:Units", "ssd:Enumerations", "ssd:DefaultExperiment"}
    for child in root.childNodes:
        if child.nodeType == child.ELEMENT_NODE and child.tagName not in allowed:
            raise AssertionError(f"wrong xml schema detected: <{child.tagName}> at the SSD root")
    system = _first_child(root, "ssd:System")
    annotations = _first_child(system, "ssd:Annotations")
    first = _first_child(annotations, "ssc:Annotation") if annotations else None
    if first is None or first.getAttribute("type") != "org.openmodelica":
        raise AssertionError("[NewSystem] internal error: no org.openmodelica annotation first in the system")
    information = _first_child(_first_child(first, "oms:Annotations"), "oms:SimulationInformation")
    master = _first_child(information, "oms:FixedStepMaster")
    assert master is not None and master.getAttribute("description"), "no fixed-step master: not a wc system"
    return {
        "type": "wc",
        "solver": master.getAttribute("description"),
        "stepSize": float(master.getAttribute("stepSize")),
        "relativeTolerance": float(master.getAttribute("relativeTolerance")),
    }


def test_every_ssd_carries_omsimulators_annotation_first_in_the_system_and_ours_after_it(package, tmp_path):
    experiment = load_experiment("fsa")
    for ssd_name in ("SystemStructure.ssd", "PSO_study.ssd", "PSO_coactivation.ssd"):
        root = validate_ssd(package, ssd_name)  # still valid SSP 1.0
        assert root.find("ssd:Annotations", NS) is None, f"{ssd_name}: an annotation at the SSD root"
        system = root.find("ssd:System", NS)
        assert system[-1].tag == f"{{{NS['ssd']}}}Annotations"  # SSP 1.0's place: the system's last child
        types = [a.get("type") for a in system.findall("ssd:Annotations/ssc:Annotation", NS)]
        assert types == ["org.openmodelica", ANNOTATION_TYPE], ssd_name
        ours = system.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION_TYPE}']/CoSimulation", NS)
        assert float(ours.get("communicationStepSize")) == experiment.simulation.communication_step_s
        with zipfile.ZipFile(package) as archive:
            data = archive.read(ssd_name)
        assert _omsimulator_reading(data) == {
            "type": "wc",
            "solver": "oms-ma",
            "stepSize": experiment.simulation.communication_step_s,
            "relativeTolerance": experiment.simulation.fmu_tolerance,
        }
    # the reading has teeth: the annotation at the root, or ours first, is what OMSimulator refuses
    at_root = data.replace(
        b"</ssd:SystemStructureDescription>", b"<ssd:Annotations/></ssd:SystemStructureDescription>"
    )
    with pytest.raises(AssertionError, match="wrong xml schema"):
        _omsimulator_reading(at_root)
    swapped = data.replace(b'type="org.openmodelica"', b'type="x"').replace(
        f'type="{ANNOTATION_TYPE}"'.encode(), b'type="org.openmodelica"'
    )
    with pytest.raises(AssertionError, match="internal error|fixed-step master"):
        _omsimulator_reading(swapped)
    # and SSP 1.0 fixes the place: the system's annotations moved before its elements are invalid
    tree = ET.fromstring(data)
    system = tree.find("ssd:System", NS)
    annotations = system.find("ssd:Annotations", NS)
    system.remove(annotations)
    system.insert(0, annotations)
    with pytest.raises(Exception, match="(?s)Failed to validate.*not expected"):
        validate_tree(etree.fromstring(ET.tostring(tree)), "SystemStructureDescription.xsd")


def test_connections_join_variables_of_the_same_name_and_unit(package, tmp_path):
    root = _read(package, "SystemStructure.ssd")
    connections = {
        (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        for c in root.iter(f"{{{NS['ssd']}}}Connection")
    }
    assert connections == {("plant", s.fmu_variable, "controller", s.fmu_variable) for s in PLANT_TO_SNS} | {
        ("controller", s.fmu_variable, "plant", s.fmu_variable) for s in SNS_TO_PLANT
    }
    with zipfile.ZipFile(package) as archive:
        archive.extractall(tmp_path)
    fmus = {
        "plant": LoadedFmu(tmp_path / "resources" / "BlockPerson.fmu"),
        "controller": LoadedFmu(tmp_path / "resources" / "SNSController.fmu"),
    }
    units = {u.get("name"): u for u in root.iter(f"{{{NS['ssc']}}}Unit")}
    for component in root.iter(f"{{{NS['ssd']}}}Component"):
        fmu = fmus[component.get("name")]
        for connector in component.iter(f"{{{NS['ssd']}}}Connector"):
            variable = fmu.variables[connector.get("name")]
            assert connector.get("kind") == variable.causality
            unit = connector.find(f"{{{NS['ssc']}}}Real").get("unit")
            assert unit == variable.unit
            factor, exponents = parse_unit(unit)
            base = units[unit].find(f"{{{NS['ssc']}}}BaseUnit").attrib
            assert {k: int(v) for k, v in base.items() if k != "factor"} == exponents
            assert float(base.get("factor", 1.0)) == factor
    for fmu in fmus.values():
        fmu.close()


def _values(package, design) -> dict[str, float]:
    return {
        p.name: float(p.value) for p in read_ssv(str(package), resource=f"resources/{design}.ssv").parameters
    }


def test_the_parameter_sets_are_the_params_files_and_the_designs_own(package, coactivation_values):
    experiment = load_experiment("fsa")
    spec = build_balance_network(experiment.balance_design())
    own = dict(zip(spec.free_parameter_names(), map(float, spec.free_parameter_defaults()), strict=True))
    sns_step = {"sns_step": experiment.simulation.sns_step_ms}
    assert _values(package, "FSA") == own | sns_step
    assert _values(package, "PSO_study") == dict(STUDY_PSO) | sns_step
    assert _values(package, "PSO_coactivation") == coactivation_values | sns_step
    # and each variant binds its own set to the controller, the plant's to the plant
    for design in DESIGNS[1:]:
        bindings = {
            c.get("name"): [b.get("source") for b in c.iter(f"{{{NS['ssd']}}}ParameterBinding")]
            for c in _read(package, f"{design}.ssd").iter(f"{{{NS['ssd']}}}Component")
        }
        assert bindings == {"plant": ["resources/plant.ssv"], "controller": [f"resources/{design}.ssv"]}


def test_the_plant_set_carries_the_platform_the_lean_and_the_readings_plant_values(
    package, plant_fmu, tmp_path
):
    values = _values(package, "plant")
    assert values["platform.amplitude"] == math.radians(1.0)
    assert values["platform.angular_frequency"] == 1.0
    assert values["platform.phase"] == 0.0 and values["body.angle"] == 0.0
    plant = LoadedFmu(plant_fmu)
    reading = get_reading(load_experiment("fsa").reading)
    for key, names in PLANT_PARAMETERS.items():
        for name in names:  # the reading's value, or the FMU's own where the reading leaves it open
            assert values[name] == reading.plant.get(key, plant.start_value(name))
    plant.close()
    # another reading with an experiment's own plant value: both reach the package
    experiment = tmp_path / "longer_arm.toml"
    experiment.write_text('[experiment]\nreading = "reconstruction_v1"\n[plant]\nmoment_arm_m = 0.06\n')
    ssp = tmp_path / "arm.ssp"
    assert (
        main(["export-ssp", "--experiment", str(experiment), "--fmu", str(plant_fmu), "--out", str(ssp)]) == 0
    )
    values = _values(ssp, "plant")
    assert values["muscle_cw.moment_arm"] == values["muscle_ccw.moment_arm"] == 0.06
    v1 = get_reading("reconstruction_v1").plant
    assert values["muscle_cw.steepness"] == v1["muscle_steepness_per_mV"]
    with zipfile.ZipFile(ssp) as archive:
        archive.extract("resources/SNSController.fmu", tmp_path)
    record = read_build_info(tmp_path / "resources" / "SNSController.fmu")
    assert record["experiment"]["reading"] == "reconstruction_v1"
    assert record["plant_start_values"]["muscle_ccw.moment_arm"] == 0.06
    assert record["plant_constants"]["moment_arm_m"] == 0.06  # T_max, hence the tension gain, follows


@pytest.fixture(scope="module")
def fmpy_case(plant_fmu, tmp_path_factory, coactivation_values):
    """A package of the first reconstruction's fsa experiment, and the Python master's 60 s runs of it."""
    out = tmp_path_factory.mktemp("ssp_v1")
    experiment = out / "fsa_v1.toml"
    experiment.write_text(f'[experiment]\nreading = "{FMPY_READING}"\n')
    study = _params_file(out / "opt", dict(STUDY_PSO), "study")
    ssp = out / "BalanceStudy.ssp"
    args = ["export-ssp", "--experiment", str(experiment), "--params", str(study), "--fmu", str(plant_fmu)]
    assert main([*args, "--out", str(ssp)]) == 0
    from pipeline.cosim.master import ClosedLoop

    x = load_experiment(experiment)
    spec = build_balance_network(x.balance_design())
    designs = {"FSA": spec.free_parameter_defaults(), "PSO": spec.free_parameter_vector(STUDY_PSO)}
    with ClosedLoop(plant_fmu, x, len(designs)) as loop:
        result = loop.run(np.array(list(designs.values())))
    assert not any(result.failures)
    return ssp, {name: result.run(i) for i, name in enumerate(designs)}


@pytest.mark.parametrize("design", ["FSA", "PSO"])
def test_fmpys_ssp_master_runs_the_package_and_gives_our_numbers_after_its_first_step(
    fmpy_case, plant_fmu, design
):
    package, runs = fmpy_case
    expected = runs[design]
    h = 0.001
    ssd_design = "FSA" if design == "FSA" else "PSO_study"
    got = run_fmpy(package, ssd_design, 60.0, h)
    every = round((expected["time_s"][1] - expected["time_s"][0]) / h)
    samples = np.arange(1, len(expected["time_s"])) * every - 1  # fmpy has no sample at t = 0
    np.testing.assert_allclose(got["time_s"][samples], expected["time_s"][1:], rtol=0, atol=1e-12)
    t = expected["time_s"][1:]
    for name in ("body_angle", "ankle_angle"):  # the angles agree over the whole run
        difference = np.abs(np.degrees(got[f"plant.{name}"][samples]) - expected[f"{name}_deg"][1:])
        assert difference.max() < ANGLE_TOL_DEG, name
    # the tensions carry fmpy's zero first step, as the linear tension ODE predicts, and agree once it is gone
    bound = {p.name: float(p.value) for p in design_parameters(package, ssd_design).parameters}
    plant_values = {k.split(".", 1)[1]: v for k, v in bound.items() if k.startswith("plant.")}
    motor = {n: expected[f"{n}_mV"][0] for n in ("motor_v_cw", "motor_v_ccw")}
    with LoadedFmu(plant_fmu) as plant:
        predicted = first_step_disturbance(plant, plant_values, motor, h)
    for name in ("tension_cw", "tension_ccw"):
        difference = np.abs(got[f"plant.{name}"][samples] - expected[f"{name}_N"][1:])
        assert difference[0] == pytest.approx(predicted[name](t[0]), rel=1e-2), name
        gone = np.array([predicted[name](ti) for ti in t]) < TENSION_TOL_N / 10
        assert gone.sum() > 0.99 * len(t)  # the transient is short against the trial
        assert difference[gone].max() < TENSION_TOL_N, name


def test_an_fmi3_package_holds_fmi3_fmus_and_validates(plant_fmu, plant_fmus, tmp_path):
    ssp = tmp_path / "fmi3.ssp"
    assert main(["export-ssp", "--fmi", "3", "--fmu", str(plant_fmu), "--out", str(ssp)]) == 0
    read_ssd(str(ssp), validate=True)
    with zipfile.ZipFile(ssp) as archive:
        for fmu in ("BlockPerson", "SNSController"):
            archive.extract(f"resources/{fmu}.fmu", tmp_path)
            with LoadedFmu(tmp_path / "resources" / f"{fmu}.fmu") as loaded:
                assert loaded.fmi_version == 3


def test_bad_arguments_are_refused_with_the_reason(plant_fmu, tmp_path, capsys):
    params = tmp_path / "loose.json"
    params.write_text(json.dumps(dict(STUDY_PSO)))
    base = ["export-ssp", "--fmu", str(plant_fmu)]
    assert main([*base, "--params", str(params), "--out", str(tmp_path / "x.ssp")]) == 2
    assert "names the optimization's cost; give a name, NAME=" in capsys.readouterr().err
    assert main([*base, "--params", f"FSA={params}", "--out", str(tmp_path / "x.ssp")]) == 2
    assert "design names must be unique" in capsys.readouterr().err
    assert main([*base, "--params", f"bad name={params}", "--out", str(tmp_path / "x.ssp")]) == 2
    assert "must be letters, digits and underscores" in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "x.zip")]) == 2
    assert "an SSP package is a .ssp file" in capsys.readouterr().err
    partial = dict(STUDY_PSO)
    del partial["Kp.I_tonic"]
    params.write_text(json.dumps(partial))
    assert main([*base, "--params", f"mine={params}", "--out", str(tmp_path / "x.ssp")]) == 2
    assert "missing free parameters ['Kp.I_tonic']" in capsys.readouterr().err
    assert not (tmp_path / "x.ssp").exists()
