"""Linearized modes of an assembly about its static equilibrium (``combviz modes``)."""

from combviz.modes.compute import ContactState, ModesResult, compute_modes

__all__ = ["ContactState", "ModesResult", "compute_modes"]
