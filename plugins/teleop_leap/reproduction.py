"""Learning from one demonstration: a GMM over (t, x, y, z, g) and Gaussian mixture regression.

The demonstrated EEF trajectory (time ``t`` in s, TCP position in ``B`` in m, gripper
closure ``g`` 0..1) is standardised per dimension and modelled by a full-covariance
Gaussian mixture ``p(t, ξ) = Σ_k π_k N([t, ξ]; μ_k, Σ_k)``, fitted by EM from a
time-sliced initialisation (component k starts on the k-th time slice, the usual choice
for trajectories). Replay is Gaussian mixture regression (Calinon 2007):

    h_k(t) = π_k N(t; μ_t,k, Σ_tt,k) / Σ_j π_j N(t; μ_t,j, Σ_tt,j)
    ξ̂(t)  = Σ_k h_k(t) [μ_ξ,k + Σ_ξt,k Σ_tt,k⁻¹ (t − μ_t,k)]

EM runs in bounded chunks (``EMFitter.step``) so a control loop can fit between ticks
without blocking; it is the textbook algorithm and matches scikit-learn's
``GaussianMixture(covariance_type="full")`` from the same initialisation (tested). Pure
NumPy; no I/O, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

LOG2PI = np.log(2.0 * np.pi)


def _log_gauss(X: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """``(n, K)`` log N(x_i; μ_k, Σ_k) by batched Cholesky factors (all components at once)."""
    d = X.shape[1]
    L = np.linalg.cholesky(covs)  # (K, d, d)
    diff = (X[None, :, :] - means[:, None, :]).transpose(0, 2, 1)  # (K, d, n)
    z = np.linalg.inv(L) @ diff  # batched 5x5 inverses: far faster than batched solve
    logdet = np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)  # (K,)
    return (-0.5 * (d * LOG2PI + (z * z).sum(axis=1)) - logdet[:, None]).T


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    m = a.max(axis=axis, keepdims=True)
    return (m + np.log(np.exp(a - m).sum(axis=axis, keepdims=True))).squeeze(axis)


def time_sliced_init(X: np.ndarray, K: int, reg: float) -> tuple[np.ndarray, ...]:
    """Weights, means, covariances of K components on K equal slices of column 0 (time)."""
    order = np.argsort(X[:, 0], kind="stable")
    parts = np.array_split(order, K)
    d = X.shape[1]
    w = np.array([len(p) for p in parts], float) / len(X)
    mu = np.stack([X[p].mean(axis=0) for p in parts])
    cov = np.stack([np.cov(X[p].T, bias=True).reshape(d, d) + reg * np.eye(d) for p in parts])
    return w, mu, cov


@dataclass
class GMM:
    """A fitted mixture in standardised units plus the standardisation (per dimension)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    offset: np.ndarray
    scale: np.ndarray
    lower_bound: float = -np.inf
    n_iter: int = 0

    def regress(self, t: np.ndarray) -> np.ndarray:
        """GMR: ``ξ̂(t)`` for times ``t`` (s) -> ``(n, d−1)`` in the original units."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        ts = (t - self.offset[0]) / self.scale[0]
        mu_t = self.means[:, 0]
        var_t = self.covariances[:, 0, 0]
        logp = (np.log(self.weights) - 0.5 * (LOG2PI + np.log(var_t))
                - 0.5 * (ts[:, None] - mu_t) ** 2 / var_t)  # (n, K)
        h = np.exp(logp - _logsumexp(logp, 1)[:, None])
        gain = self.covariances[:, 1:, 0] / var_t[:, None]  # (K, d-1)
        cond = self.means[None, :, 1:] + gain[None] * (ts[:, None, None] - mu_t[None, :, None])
        xs = (h[:, :, None] * cond).sum(axis=1)
        return xs * self.scale[1:] + self.offset[1:]


class EMFitter:
    """EM for a full-covariance GMM, runnable a few iterations at a time.

    Args:
        X: ``(n, d)`` data, column 0 = time.
        n_components: K. reg_covar: added to the covariance diagonals (standardised units).
        tol: stop when the mean log-likelihood improves less than this. max_iter: cap.
        standardise: z-score each column first (the GMM keeps the transform).
        init: optional ``(weights, means, covariances)`` in standardised units.
    """

    def __init__(self, X: np.ndarray, n_components: int = 12, reg_covar: float = 1e-6,
                 tol: float = 1e-5, max_iter: int = 300, standardise: bool = True,
                 init: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[0] < 2 * n_components or not np.all(np.isfinite(X)):
            raise ValueError(f"need finite (n, d) data with n ≥ {2 * n_components}, got "
                             f"{X.shape}")
        self.offset = X.mean(axis=0) if standardise else np.zeros(X.shape[1])
        sd = X.std(axis=0) if standardise else np.ones(X.shape[1])
        self.scale = np.where(sd > 1e-9, sd, 1.0)
        self.X = (X - self.offset) / self.scale
        self.reg = reg_covar
        self.tol = tol
        self.max_iter = max_iter
        w, mu, cov = init if init is not None else time_sliced_init(self.X, n_components,
                                                                    reg_covar)
        self.w, self.mu, self.cov = w.copy(), mu.copy(), cov.copy()
        self.lower_bound = -np.inf
        self.n_iter = 0
        self.converged = False

    def step(self, iterations: int = 1) -> bool:
        """Run up to ``iterations`` EM iterations; True once converged (or at max_iter)."""
        X = self.X
        n, d = X.shape
        for _ in range(iterations):
            if self.converged:
                break
            # E step
            logp = _log_gauss(X, self.mu, self.cov) + np.log(self.w)
            norm = _logsumexp(logp, 1)
            resp = np.exp(logp - norm[:, None])
            lb = float(norm.mean())
            # M step
            nk = resp.sum(axis=0) + 10 * np.finfo(float).eps
            self.w = nk / n
            self.mu = (resp.T @ X) / nk[:, None]
            diff = X[None, :, :] - self.mu[:, None, :]  # (K, n, d)
            weighted = diff * resp.T[:, :, None]
            self.cov = weighted.transpose(0, 2, 1) @ diff / nk[:, None, None] \
                + self.reg * np.eye(d)
            self.n_iter += 1
            if abs(lb - self.lower_bound) < self.tol or self.n_iter >= self.max_iter:
                self.converged = True
            self.lower_bound = lb
        return self.converged

    def model(self) -> GMM:
        """The current mixture (usable before convergence too)."""
        return GMM(self.w.copy(), self.mu.copy(), self.cov.copy(), self.offset.copy(),
                   self.scale.copy(), self.lower_bound, self.n_iter)


def fit(X: np.ndarray, n_components: int = 12, **kw: Any) -> GMM:
    """Fit to convergence in one call."""
    f = EMFitter(X, n_components, **kw)
    while not f.step(50):
        pass
    return f.model()
