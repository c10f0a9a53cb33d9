"""Helpers shared across the test packages."""

from __future__ import annotations


def without_timing(value):
    """A JSON document without its wall times and provenance, which differ between equal runs."""
    if isinstance(value, dict):
        return {k: without_timing(v) for k, v in value.items() if k not in ("wall_time_s", "provenance")}
    if isinstance(value, list):
        return [without_timing(v) for v in value]
    return value
