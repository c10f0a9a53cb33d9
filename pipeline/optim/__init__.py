"""Reusable optimizers, independent of the study: they see a problem as a cost over a box.

What both optimizers share (one owner each)
-------------------------------------------
problem     the search space (seed, box, names, fixed values, context), the two-stage helper, the checks of
            ``minimize``'s arguments
config      the checks of the settings' numbers, their dict form, the run identity and its fingerprint
evaluate    the batch ``evaluate`` callback from a per-candidate cost; the penalty of non-finite costs
checkpoint  the checksummed checkpoint envelope, its errors, the rules of a fresh and of a resumed run
history     the per-epoch record, the history CSV, the check of a stored result's summary
progress    the progress callback interface and the default report

The optimizers, on top of it (neither imports the other)
--------------------------------------------------------
pso    particle swarm optimization (Hilts & Hunt's modified PSO), with checkpoints and resume
cmaes  CMA-ES through pycma, on the same problem, checkpoint and result interface
"""
