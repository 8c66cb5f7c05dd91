"""Linearized modes of an assembly about its static equilibrium (``combviz modes``).

The names below load ``compute`` on first use (PEP 562), so that importing the package's
``commands`` to build combviz's parser does not import scipy and the engine."""

__all__ = ["ContactState", "ModesResult", "compute_modes"]


def __getattr__(name: str):
    if name in __all__:
        from combviz.modes import compute

        return getattr(compute, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
