"""Benchmarks of the co-simulation and the optimization (`make bench`); figures go to build/bench."""
