"""Helpers shared by the SNS tests."""

from pipeline.sns.fsa import NetworkBuilder


def standard_neuron(builder: NetworkBuilder, name: str, **overrides) -> str:
    """A neuron with the FSA defaults (5 nF, 1 uS, -60 mV) unless overridden."""
    values = {"C_m": 5.0, "G_m": 1.0, "E_r": -60.0} | overrides
    return builder.neuron(name, **values)
