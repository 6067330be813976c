"""Small uncertain ARX units shared by the uncertainty-propagation tests."""

from __future__ import annotations

import numpy as np

from plantwise.models import ARX


def uncertain_arx(a, b, nk=1, std=0.1, inputs=("u",)) -> ARX:
    """ARX unit with independent parameter standard deviations ``std`` (noise variance 1)."""
    b = [b] if np.ndim(b[0]) == 0 else b
    d = len(a) - 1 + sum(len(x) for x in b)
    return ARX(a=a, b=b, nk=nk, Ts=1.0, covariance=np.eye(d) * std**2, noise_variance=1.0,
               input_names=list(inputs), output_names=["y"])
