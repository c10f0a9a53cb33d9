"""Synthetic nervous system, co-simulation master, cost functions and PSO for the balance study."""
