"""The tick's small linear algebra (console.kinematics.linalg) against NumPy's."""

from __future__ import annotations

import numpy as np
import pytest

from console.kinematics.linalg import all_finite, is_positive_definite, spd_solve, sym_eigvals


@pytest.mark.parametrize("shape", [(6,), (6, 6), (4, 4), (9, 9), (200,)])
def test_all_finite_matches_numpy(shape):
    rng = np.random.default_rng(len(shape) * 100 + shape[0])
    for _ in range(50):
        x = rng.normal(size=shape) * 10.0 ** rng.integers(-3, 3)
        assert all_finite(x)
        y = x.copy()
        y.flat[rng.integers(y.size)] = rng.choice([np.nan, np.inf, -np.inf])
        assert not all_finite(y)
    both = np.zeros(shape)
    both.flat[0], both.flat[-1] = np.inf, -np.inf  # a sum of nan, not of one sign
    assert not all_finite(both)
    assert all_finite(np.zeros(shape, dtype=np.int64))


def test_is_positive_definite_agrees_with_the_eigenvalues():
    rng = np.random.default_rng(5)
    for k in range(500):
        a = rng.normal(size=(6, 6))
        g = a @ a.T - rng.uniform(0.0, 2.0) * np.eye(6)  # about half of them indefinite
        lam_min = np.linalg.eigvalsh(g)[0]
        if abs(lam_min) < 1e-9:
            continue
        assert is_positive_definite(g) == (lam_min > 0), (k, lam_min)
        np.testing.assert_allclose(sym_eigvals(g), np.linalg.eigvalsh(g), atol=1e-10)
        b = rng.normal(size=(6, 2))
        x = spd_solve(g, b)
        if lam_min > 0:
            np.testing.assert_allclose(x, np.linalg.solve(g, b), rtol=1e-8, atol=1e-10)
        else:
            assert x is None
