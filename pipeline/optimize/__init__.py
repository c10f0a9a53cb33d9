"""The study's two-stage, FSA-seeded particle swarm optimization of the balance SNS."""
