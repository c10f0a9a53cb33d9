"""Shared fixtures for the SNS tests."""

import pytest

from pipeline.sns.balance import BalanceDesign, build_balance_network, tension_gain_for
from pipeline.sns.network import CompiledNetwork

# An illustrative full-scale tension for network-alone tests (N). The real value comes from the plant
# (T_max = m g h sin(8 deg) / d); these tests only need *a* gain, so nothing depends on this number.
T_FULL_SCALE_N = 1000.0


@pytest.fixture(scope="session")
def design():
    return BalanceDesign(tension_gain_nA_per_N=tension_gain_for(T_FULL_SCALE_N))


@pytest.fixture(scope="session")
def balance_spec(design):
    return build_balance_network(design)


@pytest.fixture(scope="session")
def balance_net(balance_spec):
    return CompiledNetwork(balance_spec)
