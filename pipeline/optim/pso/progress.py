"""The old home of the optimizers' progress reporting, now :mod:`pipeline.optim.progress`: kept because
``analysis/humanfit.py`` imports ``EpochProgress`` from here (issue 24: that file is being changed
elsewhere); new code imports from :mod:`pipeline.optim.progress`."""

from pipeline.optim.progress import EpochProgress

__all__ = ["EpochProgress"]
