"""The study's PSO against CMA-ES on equal evaluation budgets (``python -m pipeline compare-optimizers``)."""
