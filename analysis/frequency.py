"""The old home of the frequency responses, now :mod:`analysis.frf` (curve, estimate, bands, compare,
margins, one module a job).

Kept only because ``analysis/human.py`` imports ``FRFCurve`` and ``analysis/humanfit.py`` imports
``estimate_band_frequency_response`` from here (issue 24: those files are being changed elsewhere); new
code imports from :mod:`analysis.frf`'s modules, and this module goes once they do.
"""

from analysis.frf.curve import FRFCurve
from analysis.frf.estimate import estimate_band_frequency_response

__all__ = ["FRFCurve", "estimate_band_frequency_response"]
