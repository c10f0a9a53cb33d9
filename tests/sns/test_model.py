"""The network as data: validation with clear errors, free parameters, JSON round-trip."""

import json
import math

import numpy as np
import pytest

from pipeline.sns.model import NetworkSpec, Neuron, ParameterGroup, SpecError, Synapse
from pipeline.sns.network import CompiledNetwork


def neuron(name, **kw):
    return Neuron(name, **({"C_m": 5.0, "G_m": 1.0, "E_r": -60.0} | kw))


def synapse(name, pre, post, **kw):
    return Synapse(name, pre, post, **({"g_max": 1.0, "E_s": 0.0, "E_lo": -60.0, "E_hi": -40.0} | kw))


def small_spec(**kw):
    base = {
        "neurons": (neuron("a"), neuron("b", I_tonic=3.0), neuron("c", I_tonic=3.0)),
        "synapses": (
            synapse("a->b", "a", "b"),
            synapse("a->c", "a", "c"),
            synapse("b->c", "b", "c", g_max=2.0),
        ),
        "inputs": ("a",),
        "outputs": {"out": "c"},
        "groups": (
            ParameterGroup("bias", "neuron", ("b", "c"), ("I_tonic",)),
            ParameterGroup("fan", "synapse", ("a->b", "a->c"), ("E_s", "g_max")),
        ),
    }
    return NetworkSpec(**(base | kw))


# --------------------------------------------------------------------------------------------------
# Validation


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"C_m": 0.0}, "C_m must be positive, got 0.0 nF"),
        ({"C_m": -5.0}, "C_m must be positive"),
        ({"G_m": 0.0}, "G_m must be positive"),
        ({"E_r": math.nan}, "E_r must be finite"),
        ({"I_tonic": "3"}, "I_tonic must be a number in nA"),
    ],
)
def test_neuron_refuses_bad_numbers(kwargs, message):
    with pytest.raises(SpecError, match=message):
        neuron("x", **kwargs)


@pytest.mark.parametrize("name", ["", "1a", "a b", "a.b", None])
def test_names_must_be_identifiers(name):
    with pytest.raises(SpecError, match="name"):
        neuron(name)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"g_max": -0.1}, "g_max must be non-negative"),
        ({"E_lo": -40.0, "E_hi": -40.0}, "E_hi = -40.0 mV must exceed threshold E_lo = -40.0 mV"),
        ({"E_hi": math.inf}, "E_hi must be finite"),
        ({"study_numbers": (0,)}, "study numbers must be positive integers"),
        ({"study_numbers": (3, 3)}, "duplicates"),
    ],
)
def test_synapse_refuses_bad_numbers(kwargs, message):
    with pytest.raises(SpecError, match=message):
        synapse("s", "a", "b", **kwargs)


def test_unknown_neuron_in_synapse_is_named():
    with pytest.raises(
        SpecError, match=r"synapse 'a->z' \(postsynaptic\): unknown neuron 'z'; known neurons: a, b"
    ):
        NetworkSpec(neurons=(neuron("a"), neuron("b")), synapses=(synapse("a->z", "a", "z"),))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"inputs": ("q",)}, "input: unknown neuron 'q'"),
        ({"inputs": ("a", "a")}, "duplicate input name 'a'"),
        ({"outputs": {"out": "q"}}, "output 'out': unknown neuron 'q'"),
        ({"neurons": (neuron("a"), neuron("a"))}, "duplicate neuron name 'a'"),
        ({"neurons": ()}, "at least one neuron"),
        ({"metadata": {"x": object()}}, "metadata must be JSON-serializable"),
    ],
)
def test_spec_refuses_inconsistent_declarations(kwargs, message):
    with pytest.raises(SpecError, match=message):
        small_spec(**kwargs)


def test_study_numbers_are_unique_across_synapses():
    with pytest.raises(SpecError, match=r"study synapse numbers \[5\]"):
        small_spec(
            synapses=(
                synapse("a->b", "a", "b", study_numbers=(5,)),
                synapse("a->c", "a", "c", study_numbers=(5,)),
            )
        )


@pytest.mark.parametrize(
    ("group", "message"),
    [
        (ParameterGroup("g", "synapse", ("a->q",), ("g_max",)), "unknown synapse 'a->q'"),
        (ParameterGroup("g", "neuron", ("a->b",), ("I_tonic",)), "unknown neuron 'a->b'"),
        # b->c has g_max 2, a->b has 1: a group ties equal values only.
        (ParameterGroup("g", "synapse", ("a->b", "b->c"), ("g_max",)), "must share one value of 'g_max'"),
    ],
)
def test_group_members_must_exist_and_agree(group, message):
    with pytest.raises(SpecError, match=message):
        small_spec(groups=(group,))


def test_a_field_belongs_to_one_group_only():
    groups = (
        ParameterGroup("one", "neuron", ("b",), ("I_tonic",)),
        ParameterGroup("two", "neuron", ("b", "c"), ("I_tonic",)),
    )
    with pytest.raises(SpecError, match="neuron 'b' field 'I_tonic' is in both groups 'one' and 'two'"):
        small_spec(groups=groups)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kind": "axon"}, "kind must be 'neuron' or 'synapse'"),
        ({"fields": ("tau",)}, "unknown neuron field 'tau'"),
        ({"fields": ()}, "at least one field"),
        ({"members": ()}, "at least one member"),
    ],
)
def test_parameter_group_validation(kwargs, message):
    with pytest.raises(SpecError, match=message):
        ParameterGroup(
            **({"name": "g", "kind": "neuron", "members": ("a",), "fields": ("I_tonic",)} | kwargs)
        )


# --------------------------------------------------------------------------------------------------
# Free parameters


def test_free_parameters_are_a_flat_named_vector():
    spec = small_spec()
    assert spec.free_parameter_names() == ("bias.I_tonic", "fan.E_s", "fan.g_max")
    np.testing.assert_array_equal(spec.free_parameter_defaults(), [3.0, 0.0, 1.0])
    assert [p.unit for p in spec.free_parameters()] == ["nA", "mV", "uS"]


def test_with_free_parameters_sets_every_tied_member():
    spec = small_spec().with_free_parameters([7.0, 10.0, 0.5])
    assert spec.neuron("b").I_tonic == spec.neuron("c").I_tonic == 7.0
    assert spec.synapse("a->b").E_s == spec.synapse("a->c").E_s == 10.0
    assert spec.synapse("a->b").g_max == spec.synapse("a->c").g_max == 0.5
    assert spec.synapse("b->c").g_max == 2.0  # not in a group: untouched


def test_with_free_parameters_refuses_bad_values():
    with pytest.raises(SpecError, match="free parameter fan.g_max = -1.0: .*g_max must be non-negative"):
        small_spec().with_free_parameters([3.0, 0.0, -1.0])
    with pytest.raises(SpecError, match=r"shape \(3,\)"):
        small_spec().with_free_parameters([3.0, 0.0])


def test_free_parameter_vector_from_mapping():
    spec = small_spec()
    x = spec.free_parameter_vector({"fan.g_max": 2.0, "bias.I_tonic": 1.0, "fan.E_s": -5.0})
    np.testing.assert_array_equal(x, [1.0, -5.0, 2.0])
    with pytest.raises(SpecError, match=r"unknown free parameters \['fan.tau'\]"):
        spec.free_parameter_vector({"fan.g_max": 2.0, "bias.I_tonic": 1.0, "fan.E_s": -5.0, "fan.tau": 1.0})
    with pytest.raises(SpecError, match=r"missing free parameters \['fan.E_s'\]"):
        spec.free_parameter_vector({"fan.g_max": 2.0, "bias.I_tonic": 1.0})


def test_batch_of_free_parameters_matches_applying_each_to_the_spec():
    spec = small_spec()
    X = np.array([[3.0, 0.0, 1.0], [7.0, 10.0, 0.5], [-2.0, -80.0, 0.0]])
    batch = CompiledNetwork(spec).parameters(X)
    for k, x in enumerate(X):
        single = CompiledNetwork(spec.with_free_parameters(x)).default_parameters
        for f in ("C_m", "G_m", "E_r", "I_tonic", "g_max", "E_s", "E_lo", "E_hi"):
            np.testing.assert_array_equal(getattr(batch, f)[k], getattr(single, f)[0], err_msg=f)


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ([3.0, 0.0, -0.5], r"free parameter fan.g_max = -0.5 uS \(set 1\) must be non-negative"),
        ([3.0, math.nan, 1.0], r"free parameter fan.E_s = nan mV \(set 1\) must be finite"),
    ],
)
def test_batch_refuses_bad_values_naming_parameter_and_set(row, message):
    with pytest.raises(SpecError, match=message):
        CompiledNetwork(small_spec()).parameters(np.array([[3.0, 0.0, 1.0], row]))


def test_batch_refuses_wrong_width():
    with pytest.raises(SpecError, match=r"shape \(P, 3\)"):
        CompiledNetwork(small_spec()).parameters(np.zeros((2, 4)))


# --------------------------------------------------------------------------------------------------
# JSON


def test_json_round_trip_is_exact(balance_spec):
    for spec in (small_spec(), balance_spec):
        text = spec.to_json()
        data = json.loads(text)
        assert data["units"] == {
            "voltage": "mV",
            "current": "nA",
            "conductance": "uS",
            "capacitance": "nF",
            "time": "ms",
        }
        assert NetworkSpec.from_json(text) == spec


def test_json_file_round_trip(tmp_path):
    spec = small_spec()
    spec.save(tmp_path / "net.json")
    assert NetworkSpec.load(tmp_path / "net.json") == spec


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(units={**d["units"], "voltage": "V"}), "units .* differ from the SNS units"),
        (lambda d: d.update(format="other"), "not an SNS network file"),
        (lambda d: d.update(version=99), "unsupported network file version 99"),
        (lambda d: d.pop("neurons"), "lacks the entry 'neurons'"),
        (lambda d: d["neurons"][0].update(C_m=-1.0), "C_m must be positive"),
        (lambda d: d["neurons"][0].update(tau=5.0), "malformed entry"),
        (lambda d: d["free_parameters"].pop(), "lists free parameters"),
    ],
)
def test_json_refuses_foreign_or_broken_files(edit, message):
    data = small_spec().to_dict()
    edit(data)
    with pytest.raises(SpecError, match=message):
        NetworkSpec.from_json(json.dumps(data))


def test_json_refuses_non_json():
    with pytest.raises(SpecError, match="not valid JSON"):
        NetworkSpec.from_json("{neurons: ")
