"""Structures that workflow settings name as ``"support.unit_structures:<factory>"`` (tests only)."""

from __future__ import annotations

from plantwise.identify import GreyBoxModel
from plantwise.workflows.demo import boiler_unit


def boiler() -> GreyBoxModel:
    """The seed 2.7 boiler (inputs FF, p; output SF) with T, V, K free, Ks = 10 as in the demo plant."""
    return GreyBoxModel(lambda T, V, K: boiler_unit(T, V, K, 10.0), {"T": 6.0, "V": 200.0, "K": 80.0},
                        bounds={"T": (0.5, 50.0), "V": (10.0, 3000.0), "K": (1.0, 1000.0)}, continuous=True,
                        Ts=1.0, noise="kalman", x0="estimate")


def not_a_factory(required: float) -> GreyBoxModel:
    """A function that needs an argument: a settings file cannot name it."""
    raise AssertionError("never called")
