"""The unit system of the synthetic nervous system, declared once.

The SNS works in millivolts, nanoamperes, microsiemens, nanofarads and milliseconds. These units are
consistent: 1 nA / 1 uS = 1 mV and 1 nF * 1 mV / 1 nA = 1 ms, so the membrane equation needs no scale
factors. The plant (the FMU) works in SI units and seconds, except that its motor-neuron voltage inputs are
in millivolts. Conversions between the two time bases happen only through the helpers below.
"""

VOLTAGE = "mV"
CURRENT = "nA"
CONDUCTANCE = "uS"
CAPACITANCE = "nF"
TIME = "ms"

MS_PER_S = 1000.0


def seconds_to_ms(t_s):
    """Convert a time (or array of times) from seconds to milliseconds."""
    return t_s * MS_PER_S


def ms_to_seconds(t_ms):
    """Convert a time (or array of times) from milliseconds to seconds."""
    return t_ms / MS_PER_S
