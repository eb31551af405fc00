"""The compiled small-matrix routines of a step against LAPACK (numpy) as the independent source."""

import numpy as np
import pytest

from geoavoid.controllers.linalg import sigma_min_of, symmetric_eigen, symmetric_eigenvalues


def _matrices(rng: np.random.Generator):
    """Symmetric test matrices of every size 0-12: general, Gram of every rank, far-scaled, repeated eigenvalues."""
    for n in range(13):
        A = rng.normal(size=(n, n))
        yield A + A.T
        for rank in range(n + 1):  # J J^T of rank `rank`, as a level's Gram matrix at a singularity
            J = rng.normal(size=(n, 18))
            J[rank:] = rng.normal(size=(n - rank, rank)) @ J[:rank] if rank else 0.0
            yield J @ J.T
        for exponent in (-6, -3, 0, 3):
            J = rng.normal(size=(n, 7)) * 10.0**exponent
            yield J @ J.T
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        lam = rng.choice([1e-14, 1e-8, 1.0, 1.0 + 1e-12, 3.0], n)  # clusters and near-zero eigenvalues
        yield (Q * lam) @ Q.T
        yield np.diag(rng.choice([0.0, 1.0, 2.0], n))
        yield 2.5 * np.eye(n)


def test_symmetric_eigenvalues_are_lapacks_to_a_few_ulps_of_the_norm():
    """Householder + implicit QL against np.linalg.eigvalsh: ascending, each within 40 eps |A|_2.

    Backward stable, as LAPACK's are: the worst of 20,000 random cases was 13 eps |A|_2.
    """
    rng = np.random.default_rng(5)
    count = 0
    for A in _matrices(rng):
        A = np.ascontiguousarray(0.5 * (A + A.T))
        ours, ref = symmetric_eigenvalues(A), np.linalg.eigvalsh(A)
        assert ours.shape == ref.shape
        if len(ref):
            norm = max(np.abs(ref).max(), 1e-300)
            assert np.all(np.diff(ours) >= 0.0)
            assert np.abs(ours - ref).max() <= 40 * np.finfo(float).eps * norm, (A.shape, ours, ref)
        count += 1
    assert count > 150


def test_symmetric_eigenvalues_of_zero_far_scaled_and_non_finite_matrices():
    """Zeros for the zero matrix, LAPACK's values at 1e-200 and 1e200, NaNs for a non-finite entry.

    A far-scaled matrix is scaled by a power of two inside; the NaNs make a step's sigma_min say so.
    """
    np.testing.assert_array_equal(symmetric_eigenvalues(np.zeros((4, 4))), np.zeros(4))
    J = np.random.default_rng(7).normal(size=(6, 7))
    for factor in (1e-200, 1e200):
        A = J @ J.T * factor
        np.testing.assert_allclose(symmetric_eigenvalues(A), np.linalg.eigvalsh(A), rtol=1e-12)
    A = np.eye(3)
    for bad in (np.nan, np.inf):
        A[1, 2] = A[2, 1] = bad
        assert np.isnan(symmetric_eigenvalues(A)).all()


def test_sigma_min_is_the_smallest_singular_value():
    """sigma_min_of(J) against numpy's SVD, a full-rank and a rank-deficient J."""
    rng = np.random.default_rng(6)
    J = rng.normal(size=(6, 7))
    assert sigma_min_of(J) == pytest.approx(np.linalg.svd(J, compute_uv=False)[-1], rel=1e-12)
    J[5] = J[4]
    assert sigma_min_of(J) < 1e-7


def test_symmetric_eigen_is_lapacks_eigh_to_a_few_ulps_of_the_norm():
    """Jacobi's eigenvalues against ``np.linalg.eigh``'s, its vectors orthonormal with A U = U diag(lam).

    Random symmetric, rank-deficient Gram and far-scaled matrices of the sizes of a step's levels (0 to 12).
    """
    rng = np.random.default_rng(5)
    for trial in range(400):
        n = int(rng.integers(0, 13))
        B = rng.normal(size=(n, n))
        A = (B + B.T) / 2.0
        if trial % 3 == 1 and n > 2:
            X = rng.normal(size=(n, n - 2))
            A = X @ X.T  # rank n - 2
        A *= 10.0 ** rng.choice([-200.0, -3.0, 0.0, 3.0, 200.0])
        lam, U = symmetric_eigen(A)
        norm = max(np.linalg.norm(A, 2), np.finfo(float).tiny)
        np.testing.assert_allclose(lam, np.linalg.eigh(A)[0], rtol=0, atol=20 * np.finfo(float).eps * norm)
        np.testing.assert_allclose(U.T @ U, np.eye(n), rtol=0, atol=1e-13)
        np.testing.assert_allclose(A @ U, U * lam, rtol=0, atol=20 * np.finfo(float).eps * norm)


def test_symmetric_eigen_of_zero_and_non_finite_matrices():
    """Zero gives zeros and the identity; a NaN or an infinity gives NaNs."""
    lam, U = symmetric_eigen(np.zeros((3, 3)))
    np.testing.assert_array_equal(lam, np.zeros(3))
    np.testing.assert_array_equal(U, np.eye(3))
    for bad in (np.nan, np.inf):
        A = np.eye(3)
        A[0, 1] = A[1, 0] = bad
        lam, U = symmetric_eigen(A)
        assert np.isnan(lam).all() and np.isnan(U).all()
