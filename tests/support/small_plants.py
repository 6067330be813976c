"""Small uncertain ARX units and plants shared by the uncertainty-propagation tests."""

from __future__ import annotations

import numpy as np

from plantwise.models import ARX
from plantwise.plant import Plant


def uncertain_arx(a, b, nk=1, std=0.1, inputs=("u",)) -> ARX:
    """ARX unit with independent parameter standard deviations ``std`` (noise variance 1)."""
    b = [b] if np.ndim(b[0]) == 0 else b
    d = len(a) - 1 + sum(len(x) for x in b)
    return ARX(a=a, b=b, nk=nk, Ts=1.0, covariance=np.eye(d) * std**2, noise_variance=1.0,
               input_names=list(inputs), output_names=["y"])


def five_unit_loop(scale: float = 1.0) -> Plant:
    """M1 -> (M2 || M3) -> M4 with M5 feeding M4's output back negatively; z = M4.y.

    Parameter standard deviations 0.1 (M1, M4, M5) and 0.15 (M2, M3), times ``scale``.
    """
    p = Plant(Ts=1.0)
    p.add_input("w")
    for name, (a, b, std) in {"M1": ([1, -1.2, 0.5], [1.0, 0.3], 0.1), "M2": ([1, -0.5], [0.5], 0.15),
                              "M3": ([1, -0.3], [0.8], 0.15), "M4": ([1, -1.0, 0.4], [0.6, 0.2], 0.1),
                              "M5": ([1, -0.6, 0.2], [0.2, 0.1], 0.1)}.items():
        p.add_submodel(name, uncertain_arx(a, b, std=std * scale))
    p.connect("M1.u", "w")
    p.connect("M2.u", "M1.y")
    p.connect("M3.u", "M1.y")
    p.connect("M4.u", "M2.y + M3.y - M5.y")
    p.connect("M5.u", "M4.y")
    p.add_output("z", "M4.y")
    return p
