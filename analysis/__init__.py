"""Linearization, Peterka reference model, frequency responses, figures, tables and the report."""
