"""Malformed configuration: any experiment or profile file is either accepted or refused with the module's
error naming the file, never with another exception (tests/cosim/test_experiment.py and tests/optimize
check the messages of chosen cases; here Hypothesis writes the files)."""

from __future__ import annotations

import json
import math
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.study.experiment import ExperimentError, load_experiment
from pipeline.study.profile import ProfileError, load_profile
from pipeline.study.profile_schema import ProfileFile
from pipeline.study.schema import ExperimentFile

SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-100.0, 100.0),
    st.integers(-(2**63), 2**63 - 1),
    st.integers(-3, 100),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["sns", "passive", "required", "study", "coactivation", "compiled", "fmu", "standard"]),
)
VALUES = st.one_of(
    SCALARS, st.lists(SCALARS, max_size=3), st.dictionaries(st.sampled_from("abc"), SCALARS, max_size=2)
)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(
            value
        )  # TOML's basic strings take JSON's escapes (a lone surrogate is invalid TOML)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def documents(sections: dict[str, list[str]]):
    """TOML texts with known and unknown sections and keys, each value of any type."""
    names = st.sampled_from([*sections, "bogus"])

    def table(section):
        keys = st.sampled_from([*sections.get(section, {}), "bogus_key"]) | st.text(min_size=1, max_size=6)
        return st.dictionaries(keys, VALUES, max_size=4)

    return st.lists(
        names.flatmap(lambda s: table(s).map(lambda t: (s, t))), max_size=4, unique_by=lambda p: p[0]
    )


def render(doc) -> str:
    lines = []
    for section, table in doc:
        lines.append(f"[{section}]")
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def keys_of(model) -> dict[str, list[str]]:
    """The sections of a file's model and their keys."""
    return {name: list(field.annotation.model_fields) for name, field in model.model_fields.items()}


# two of the design's keys: values of any type for those, unknown keys for the rest
EXPERIMENT_SECTIONS = {**keys_of(ExperimentFile), "design": ["sum_bias_nA", "tau_slow_ms"]}
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(doc=documents(EXPERIMENT_SECTIONS))
def test_any_experiment_file_is_accepted_or_refused_naming_the_file(tmp_path, doc):
    path = tmp_path / "fuzz.toml"
    path.write_text(render(doc))
    try:
        experiment = load_experiment(path)
    except ExperimentError as error:
        assert str(path) in str(error)
        return
    numbers = [experiment.duration_s, experiment.body_angle_deg, *vars(experiment.platform).values()]
    numbers += [*vars(experiment.simulation).values(), *experiment.design.values()]
    assert all(math.isfinite(v) for v in numbers)


@FUZZ
@given(doc=documents(keys_of(ProfileFile)))
def test_any_profile_file_is_accepted_or_refused_naming_the_file(tmp_path, doc):
    path = tmp_path / "fuzz.toml"
    path.write_text(render(doc))
    try:
        load_profile(path)
    except ProfileError as error:
        assert str(path) in str(error)


@pytest.mark.parametrize(
    ("kind", "text", "key"),
    [
        ("profile", "pso = 5\n", "pso"),
        ("profile", "[analysis]\namplitudes_deg = [nan]\n", "analysis.amplitudes_deg"),
        ("profile", "[analysis]\nhuman_amplitudes_deg = [inf]\n", "analysis.human_amplitudes_deg"),
        ("profile", "[analysis]\ncycles = -3\n", "analysis.cycles"),
        ("experiment", "[experiment]\nduration_s = 1e300\n", "experiment.duration_s"),
        (
            "experiment",
            "[cost]\nweight_angles = 0\nweight_tensions = 0\nweight_rough = 0\nweight_coactivation = 0\n",
            "the cost weights are all 0 (weight_angles = 0",
        ),
        ("profile", "[human_fit]\npopulation = 1\n", "human_fit.population"),
        ("profile", '[replication]\ncompare_readings = ["literal"]\n', "replication.compare_readings"),
    ],
    ids=[
        "section-not-a-table",
        "nan-amplitude",
        "infinite-frequency",
        "negative-periods",
        "endless-run",
        "all-weights-zero",
        "fit-population-of-one",
        "unknown-reading-to-compare",
    ],
)
def test_more_bad_configurations_are_refused_naming_the_key(tmp_path, kind, text, key):
    path = tmp_path / f"{kind}.toml"
    path.write_text(text)
    load, error = (load_profile, ProfileError) if kind == "profile" else (load_experiment, ExperimentError)
    with pytest.raises(error) as refused:
        load(path)
    assert str(path) in str(refused.value) and key in str(refused.value)


@pytest.mark.parametrize(
    ("kind", "text", "message"),
    [
        # the bounds of a list's elements, and an interval with its unit
        (
            "profile",
            "[comparison]\nbudgets = [1.0, 1.5]\n",
            "comparison.budgets[1] = 1.5 is out of range; expected 0 < value <= 1",
        ),
        (
            "profile",
            "[comparison]\nbudgets = []\n",
            "comparison.budgets = [] has 0 entries; expected at least 1",
        ),
        (
            "profile",
            "[replication]\nsobol_samples = 100\n",
            "replication.sobol_samples = 100; expected a power",
        ),
        ("profile", "[pso]\ntonic_range = [0.5, 2000.0]\n", "expected an upper factor < 1000"),
        ("profile", "[pso]\ntonic_range = [2.0, 3.0]\n", "expected factors 0 < lower < 1 < upper"),
        ("profile", "[human_fit]\nseed = -1\n", "human_fit.seed = -1 is out of range; expected value >= 0"),
        ("profile", "[cmaes]\npopulation = 2.5\n", "cmaes.population must be a int, got 2.5"),
        (
            "experiment",
            "[simulation]\ncommunication_step_ms = 200.0\n",
            "simulation.communication_step_ms = 200.0 is out of range; expected 0 < value <= 100 ms",
        ),
        (
            "experiment",
            "[cost]\nroughness_offset = true\n",
            "cost.roughness_offset must be a str or float, got True",
        ),
        ("experiment", '[plant]\nmoment_arm_m = "long"\n', "plant.moment_arm_m must be a float, got 'long'"),
    ],
)
def test_the_typed_models_messages_name_the_key_and_the_bound(tmp_path, kind, text, message):
    path = tmp_path / f"{kind}.toml"
    path.write_text(text)
    load, error = (load_profile, ProfileError) if kind == "profile" else (load_experiment, ExperimentError)
    with pytest.raises(error) as refused:
        load(path)
    assert str(refused.value).startswith(f"{path}: ") and message in str(refused.value)


def test_keys_a_file_leaves_out_take_their_owners_defaults(tmp_path):
    """The models hold no copies of the optimizers', the protocol's or the experiment's defaults: what a
    file does not set is what the owner would have chosen."""
    from pipeline.optim.cmaes import CMAESConfig
    from pipeline.optim.problem import DEFAULT_BAND
    from pipeline.optim.pso import PSOConfig
    from pipeline.study.experiment import Cost, Platform, Simulation
    from pipeline.study.protocol import Protocol

    path = tmp_path / "bare.toml"
    path.write_text('[optimize]\nexperiment = "fsa_quick"\n')
    profile = load_profile(path)
    assert profile.pso == PSOConfig(rng_seed=profile.pso.rng_seed)
    assert profile.cmaes.sigma == CMAESConfig().sigma and profile.cmaes.population == CMAESConfig().population
    assert profile.band == DEFAULT_BAND and profile.protocol == Protocol()
    path.write_text('[experiment]\ndescription = "bare"\n')
    experiment = load_experiment(path)
    assert (experiment.platform, experiment.simulation, experiment.cost) == (Platform(), Simulation(), Cost())


def test_overrides_are_checked_as_the_files_values_are():
    with pytest.raises(ProfileError, match=r"quick.toml: optimize.cost = 'cheap'; expected one of"):
        load_profile("quick", cost="cheap")
    with pytest.raises(ProfileError, match=r"quick.toml: pso.seed must be a int, got 1.5"):
        load_profile("quick", seed=1.5)
    assert load_profile("quick", seed=7).pso.rng_seed == 7


def test_an_experiment_changed_in_code_is_checked_against_the_same_bounds():
    import dataclasses

    from pipeline.study.experiment import validate

    fsa = load_experiment("fsa")
    with pytest.raises(
        ExperimentError, match=r"fsa.toml: experiment.duration_s = -2.0 is out of range; expected 0 <"
    ):
        validate(dataclasses.replace(fsa, duration_s=-2.0))
    steps = dataclasses.replace(fsa.simulation, fmu_tolerance=0.5)
    with pytest.raises(ExperimentError, match=r"simulation.fmu_tolerance = 0.5 is out of range"):
        validate(dataclasses.replace(fsa, simulation=steps))


def test_command_line_values_for_profile_keys_are_held_to_the_keys_bounds():
    from pipeline.study.profile_schema import check_profile_keys

    check_profile_keys("the command line", "comparison", seeds=3, budgets=[0.5, 1.0])
    check_profile_keys("the command line", "comparison", seeds=None, budgets=None)
    with pytest.raises(ValueError, match=r"^the command line: comparison.budgets\[0\] = 1.5 is out of range"):
        check_profile_keys("the command line", "comparison", budgets=[1.5])
    with pytest.raises(ValueError, match=r"^the command line: replication.seeds = 0 is out of range"):
        check_profile_keys("the command line", "replication", seeds=0)
