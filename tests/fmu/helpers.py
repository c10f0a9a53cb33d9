"""Helpers of the FMU tests: started instances, expected refusals."""

from __future__ import annotations

import ctypes

import pytest
from fmpy.fmi1 import FMICallException

from fmu.runtime import MessageLog

FMI2_ERROR = 3


def started(fmu, inputs=None, tolerance=None):
    """A co-simulation instance after initialization, with the given inputs set."""
    s = fmu.instantiate()
    s.setupExperiment(tolerance=tolerance)
    s.enterInitializationMode()
    s.exitInitializationMode()
    if inputs:
        s.setReal([fmu.vr[n] for n in inputs], list(inputs.values()))
    return s


def expect_error(call, log: MessageLog, fragment: str):
    """`call()` must fail with fmi2Error and log a message containing `fragment`."""
    with pytest.raises(FMICallException) as error:
        call()
    assert error.value.status == FMI2_ERROR
    assert fragment in log.last("ERROR"), log.records


def raw_call(instance, function: str, argtypes: list, *args) -> int:
    """Call an FMI function of the instance's binary that fmpy's class for this interface does not offer
    (e.g. fmi2DoStep on a model-exchange instance); raise like fmpy for a status worse than a warning."""
    f = getattr(instance.dll, function)
    f.argtypes, f.restype = argtypes, ctypes.c_int
    status = f(*args)
    if status > 1:
        raise FMICallException(function, status)
    return status
