"""The one stability test: its tolerance on boundary cases, and every caller using it."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from plantwise.errors import ModelError, StabilityError
from plantwise.linalg.stability import STABILITY_TOL, is_stable, require_stable, stable_poles
from plantwise.models import StateSpace
from plantwise.reduce import balanced_truncation, hinf_norm, stable_part

EPS = np.finfo(float).eps


def _rotation(radius, angle=0.7):
    """A real 2x2 matrix with the complex poles radius * exp(+-i angle)."""
    c, s = np.cos(angle), np.sin(angle)
    return radius * np.array([[c, -s], [s, c]])


@pytest.mark.parametrize(
    ("A", "discrete", "stable"),
    [
        ([[0.0]], False, False),  # an integrator, exactly on the boundary
        (np.diag([-1.0, 1e-17]), False, False),  # an integrator computed with a rounding error of either sign
        (np.diag([-1.0, -1e-17]), False, False),
        (np.diag([-1.0, -1e-9]), False, True),  # a genuine slow mode lies far inside the rounding band
        ([[-1e-17]], False, True),  # alone, the same pole is a (very slow) stable mode: the test is scale-free
        ([[1.0]], True, False),
        ([[1.0 - 1e-15]], True, False),  # z = 1 up to rounding
        ([[-1.0]], True, False),
        ([[1.0 - 1e-9]], True, True),
        (_rotation(1.0), True, False),  # complex pair on the unit circle
        (_rotation(1.0 - 1e-6), True, True),
        ([[-2.0, 1e6], [0.0, -1.0]], False, True),  # non-normal but stable
        (np.zeros((0, 0)), False, True),  # no poles
    ],
)
def test_poles_within_rounding_of_the_boundary_count_as_on_it(A, discrete, stable):
    assert is_stable(A, discrete=discrete) is stable


def test_the_band_scales_with_the_norm_of_A_in_continuous_time():
    # A pole at -1e-10 is stable for ||A|| = 1 but within rounding of 0 next to a pole at -1e4.
    assert is_stable(np.diag([-1e-10, -1.0]), discrete=False)
    assert not is_stable(np.diag([-1e-10, -1e4]), discrete=False)
    scale = 1e4
    edge = STABILITY_TOL * scale
    assert stable_poles([-2 * edge, -0.5 * edge], scale, discrete=False).tolist() == [True, False]


def test_margin_shrinks_the_region():
    assert is_stable([[0.95]], discrete=True) and not is_stable([[0.95]], discrete=True, margin=0.1)
    assert is_stable([[-0.5]], discrete=False, margin=0.4) and not is_stable([[-0.5]], discrete=False, margin=0.6)
    for margin in (-0.1, float("nan"), True):
        with pytest.raises(ModelError, match="margin"):
            is_stable([[0.5]], discrete=True, margin=margin)
    with pytest.raises(ModelError, match="< 1"):
        is_stable([[0.5]], discrete=True, margin=1.0)


def test_sparse_and_dense_matrices_give_the_same_answer():
    A = sp.diags_array([-1.0, -2.0, 0.0]).tocsr()
    assert is_stable(A, discrete=False) is is_stable(A.toarray(), discrete=False) is False


def test_require_stable_names_the_worst_pole_and_the_remedy():
    with pytest.raises(StabilityError, match=r"balanced reduction needs .* z = -1\.2 \(\|z\| = 1\.2\).*stable_only"):
        require_stable(np.diag([0.5, -1.2, 1.1]), discrete=True, what="balanced reduction", remedy="use stable_only")
    with pytest.raises(StabilityError, match=r"s = 0\.3"):
        require_stable(np.diag([-1.0, 0.3, 0.1]), discrete=False)
    require_stable(np.diag([-1.0, -0.3]), discrete=False)
    with pytest.raises(ModelError, match="NaN"):
        require_stable([[np.nan]], discrete=False)
    with pytest.raises(ModelError, match="square"):
        require_stable(np.ones((2, 3)), discrete=False)


def test_statespace_reduction_and_norms_share_the_test():
    integrator = StateSpace(np.diag([-1.0, 1e-17]), [[1.0], [1.0]], [[1.0, 1.0]], Ts=None)
    assert not integrator.is_stable()
    with pytest.raises(StabilityError, match="stable_only"):
        balanced_truncation(integrator, 1)
    stable, rest = stable_part(integrator)
    assert stable.n_states == 1 and rest is not None and rest.n_states == 1
    assert hinf_norm(integrator) == float("inf")
    nearly = StateSpace([[1.0 - 1e-15]], [[1.0]], [[1.0]], Ts=1.0)
    assert not nearly.is_stable() and hinf_norm(nearly) == float("inf")


@pytest.mark.parametrize("A", [[[1e140]], [[5e149, 0.1], [0.0, 0.2]], [[0.5, 1e200], [0.0, 0.3]]])
def test_eigenvalues_of_extreme_triangular_matrices_are_their_diagonal(A):
    # scipy.linalg.eigvals (1.17.1) gives 1.49e138 for [[1e140]]; the diagonal is the oracle
    from plantwise.linalg.stability import eigenvalues

    np.testing.assert_allclose(np.sort(eigenvalues(A).real), np.sort(np.diag(np.asarray(A))), rtol=1e-12)
    assert is_stable(A, discrete=True) is bool(np.max(np.abs(np.diag(np.asarray(A)))) < 1)
