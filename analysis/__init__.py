"""Experiments: closed-loop flock simulation, scenarios, sweeps, curves, reports and the
command line (``python -m analysis --help``)."""

__all__: list[str] = []
