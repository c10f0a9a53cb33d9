"""Synthetic nervous system: non-spiking conductance neurons, graded synapses, FSA design rules and the
balance network of McNeal & Hunt.

Modules
-------
model      the network as data (Neuron, Synapse, ParameterGroup, NetworkSpec), JSON round-trip
equations  the study's eqs. 1-4, written once for numpy and casadi
network    CompiledNetwork: batched numpy step/derivative, casadi Functions, steady states
fsa        Functional Subnetwork Approach design rules and a NetworkBuilder
balance    the PD + torque-feedback balance network (BalanceDesign, build_balance_network)
diagram    SVG wiring diagram of a spec
cli        the ``python -m pipeline network`` subcommand
"""
