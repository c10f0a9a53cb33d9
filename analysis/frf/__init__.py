"""Frequency responses, one module a job (compute only; plotting is in :mod:`analysis.bode`):

curve     the curve type (:class:`~analysis.frf.curve.FRFCurve`), phase unwrapping, angle-only responses
estimate  the empirical estimators: over whole stimulus cycles (PRTS, multisine, sine sequence), and
          over Peterka's bands (with a model's band average)
bands     Peterka's frequency bands of a PRTS
compare   RMS gain and phase differences between curves, FRF tables and their CSV
margins   stability margins of a loop transfer
"""
