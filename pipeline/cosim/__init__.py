"""Closed-loop co-simulation: fmpy steps the plant FMU against the Python SNS; experiments and costs."""
