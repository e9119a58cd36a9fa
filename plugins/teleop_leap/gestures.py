"""Static-gesture classifier: one tied-covariance GMM per gesture (DESIGN.md §9).

Training uses scikit-learn (``GaussianMixture``, EM with k-means initialisation), one
model per gesture. Inference never calls scikit-learn: for gesture ``g`` with mixture
weights ``w_gk``, means ``μ_gk`` and the Cholesky factor ``P_g`` of its tied precision
(``Σ_g⁻¹ = P_g P_gᵀ``, scikit-learn's ``precisions_cholesky_``)::

    log p_g(x) = logsumexp_k [ log w_gk − d/2 · log 2π + log det P_g − ½ ‖(x − μ_gk)ᵀ P_g‖² ]

evaluated for every gesture and component at once with one matrix product. The label is
``argmax_g log p_g(x)`` when that is above the rejection threshold ``p0`` (nats), else 0.

Models are saved as a portable ``.npz`` (plain float / string arrays, no pickle).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from console import ConsoleError, require

FORMAT = "teleop-gestures/1"


class GestureModelError(ConsoleError):
    """A gesture model file or its inputs are invalid."""

    title = "gesture model error"


class GestureClassifier:
    """Per-gesture tied GMMs with a vectorised scorer and a rejection threshold.

    Attributes:
        labels_: ``(G,)`` gesture ids, ascending.
        names: gesture id -> name.
        p0: rejection threshold on the best log-likelihood (nats).
        weights_: ``(G, K)`` mixture weights.
        means_: ``(G, K, d)`` component means (feature units, rad).
        precisions_cholesky_: ``(G, d, d)`` tied precision Cholesky factors.
        models_: the scikit-learn models when trained or built from them (else empty).
    """

    def __init__(self, p0: float | None = None, names: Mapping[int, str] | None = None
                 ) -> None:
        self.p0 = p0
        self.names: dict[int, str] = dict(names or {})
        self.labels_ = np.zeros(0, dtype=int)
        self.models_: dict[int, Any] = {}
        self.weights_ = np.zeros((0, 0))
        self.means_ = np.zeros((0, 0, 0))
        self.precisions_cholesky_ = np.zeros((0, 0, 0))
        self.meta: dict[str, str] = {}

    # ------------------------------------------------------------------ building
    def fit(self, X: np.ndarray, y: np.ndarray, n_components: int = 3,
            covariance_type: str = "tied", random_state: int | None = 0,
            p0_quantile: float = 0.001, p0_margin: float = 3.0) -> GestureClassifier:
        """Train one ``GaussianMixture`` per gesture label in ``y``.

        When ``p0`` was not given, it is set from the training data: the ``p0_quantile``
        quantile of every training sample's own-gesture log-likelihood, minus
        ``p0_margin`` nats.

        Args:
            X: ``(n, d)`` features (bending angles, rad).
            y: ``(n,)`` gesture ids (> 0).
            n_components: mixture components per gesture (K).
            covariance_type: must be ``"tied"`` (the vectorised scorer's form).
            random_state: seed of scikit-learn's k-means initialisation.
        """
        X = np.asarray(X, dtype=float)
        y = np.asarray(y)
        if X.ndim != 2 or len(X) != len(y):
            raise GestureModelError(f"X must be (n, d) matching y (n,), got {X.shape}, {y.shape}")
        if not np.all(np.isfinite(X)):
            raise GestureModelError("training features contain NaN or Inf")
        if covariance_type != "tied":
            raise GestureModelError(
                f"covariance_type {covariance_type!r} is not supported; use 'tied'")
        labels = np.unique(y)
        if np.any(labels <= 0):
            raise GestureModelError("gesture labels must be positive (0 means rejected)")
        models = {}
        require("sklearn", "teleop-console[leap]")
        from threadpoolctl import threadpool_limits  # a scikit-learn dependency

        with threadpool_limits(limits=1):  # k-means threads only spin on a shared machine
            for label in labels:
                models[int(label)] = self._fit_one(X, y, label, n_components, random_state)
        self._set_from_sklearn(models)
        if self.p0 is None:
            ll = self.log_likelihoods(X)
            own = ll[np.arange(len(y)), np.searchsorted(self.labels_, y)]
            self.p0 = float(np.quantile(own, p0_quantile) - p0_margin)
        return self

    @staticmethod
    def _fit_one(X: np.ndarray, y: np.ndarray, label: int, n_components: int,
                 random_state: int | None) -> Any:
        from sklearn.mixture import GaussianMixture

        Xg = X[y == label]
        if len(Xg) < n_components * (X.shape[1] + 1):
            raise GestureModelError(
                f"gesture {int(label)} has {len(Xg)} samples; too few for "
                f"{n_components} components")
        gmm = GaussianMixture(n_components=n_components, covariance_type="tied",
                              random_state=random_state)
        return gmm.fit(Xg)

    @classmethod
    def from_sklearn(cls, models: Mapping[int, Any], p0: float,
                     names: Mapping[int, str] | None = None) -> GestureClassifier:
        """Build from fitted scikit-learn ``GaussianMixture`` models (tied), by gesture id."""
        clf = cls(p0=p0, names=names)
        clf._set_from_sklearn(models)
        return clf

    def _set_from_sklearn(self, models: Mapping[int, Any]) -> None:
        if not models:
            raise GestureModelError("no gesture models given")
        labels = sorted(int(k) for k in models)
        ks = set()
        for k in labels:
            m = models[k]
            if getattr(m, "covariance_type", None) != "tied":
                raise GestureModelError(
                    f"gesture {k}: covariance_type must be 'tied', got "
                    f"{getattr(m, 'covariance_type', None)!r}")
            if not hasattr(m, "precisions_cholesky_"):
                raise GestureModelError(f"gesture {k}: the model is not fitted")
            ks.add(m.n_components)
        if len(ks) != 1:
            raise GestureModelError(f"all gestures need the same n_components, got {sorted(ks)}")
        self.models_ = {k: models[k] for k in labels}
        self._set(np.array(labels),
                  np.stack([models[k].weights_ for k in labels]),
                  np.stack([models[k].means_ for k in labels]),
                  np.stack([models[k].precisions_cholesky_ for k in labels]))

    def _set(self, labels: np.ndarray, weights: np.ndarray, means: np.ndarray,
             prec_chol: np.ndarray) -> None:
        G, K, d = means.shape
        if weights.shape != (G, K) or prec_chol.shape != (G, d, d) or labels.shape != (G,):
            raise GestureModelError(
                f"inconsistent model arrays: labels {labels.shape}, weights {weights.shape}, "
                f"means {means.shape}, precisions_cholesky {prec_chol.shape}")
        for arr, what in ((weights, "weights"), (means, "means"),
                          (prec_chol, "precisions_cholesky")):
            if not np.all(np.isfinite(arr)):
                raise GestureModelError(f"model {what} contain NaN or Inf")
        if np.any(weights <= 0.0):
            raise GestureModelError("mixture weights must be positive")
        self.labels_ = labels.astype(int)
        self.weights_ = weights
        self.means_ = means
        self.precisions_cholesky_ = prec_chol
        self._d = d
        self._gk = (G, K)
        # Flattened scorer over every (gesture, component) pair j = (g, k):
        #   Y = x @ W − m,  W = [P_g for each j] (d, G·K·d),  m = [μ_gk P_g for each j]
        #   a_j = c_j − ½ Σ_e Y_je²  = c_j + (Y ∘ Y) @ S,  S sums each block of d with −½.
        self._W = np.ascontiguousarray(
            np.repeat(prec_chol[:, None], K, axis=1).transpose(2, 0, 1, 3).reshape(d, G * K * d))
        self._m = np.einsum("gkd,gde->gke", means, prec_chol).reshape(G * K * d)
        self._S = np.kron(np.eye(G * K), np.full((d, 1), -0.5))
        logdet = np.log(np.diagonal(prec_chol, axis1=1, axis2=2)).sum(axis=1)  # (G,)
        self._c = (np.log(weights) - 0.5 * d * np.log(2.0 * np.pi)
                   + logdet[:, None]).reshape(G * K)

    # ------------------------------------------------------------------ inference
    @property
    def n_features(self) -> int:
        """Feature dimension d."""
        return int(self.means_.shape[2]) if self.means_.size else 0

    def log_likelihoods(self, X: np.ndarray) -> np.ndarray:
        """``(n, G)`` log-likelihood of each sample under each gesture model (nats).

        Equals ``models_[g].score_samples(X)`` column by column.
        """
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if not self.labels_.size:
            raise GestureModelError("the classifier is not fitted")
        if X.shape[-1] != self._d:
            raise GestureModelError(f"expected {self._d} features, got {X.shape[-1]}")
        G, K = self._gk
        Y = X @ self._W - self._m
        a = ((Y * Y) @ self._S + self._c).reshape(X.shape[0], G, K)
        amax = a.max(axis=2)
        return amax + np.log(np.exp(a - amax[..., None]).sum(axis=2))

    def predict_scores(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Labels ``(n,)`` (0 = rejected) and best log-likelihoods ``(n,)``.

        Non-finite feature rows are rejected (label 0, log-likelihood ``-inf``).
        """
        ll = self.log_likelihoods(X)
        best = ll.argmax(axis=1)
        score = ll[np.arange(len(ll)), best]
        score = np.where(np.isfinite(score), score, -np.inf)
        p0 = -np.inf if self.p0 is None else self.p0
        labels = np.where(score > p0, self.labels_[best], 0)
        return labels, score

    def predict(self, X: np.ndarray) -> np.ndarray:
        """``(n,)`` gesture ids, 0 where the best log-likelihood is not above ``p0``."""
        return self.predict_scores(X)[0]

    def classify(self, x: np.ndarray) -> tuple[int, float]:
        """One frame ``(d,)`` -> ``(label, best log-likelihood)``; the per-frame path.

        The same expression as ``log_likelihoods`` on one row, with no per-call checks
        beyond the shape (this is what runs at the tracker's frame rate).
        """
        if x.shape != (self._d,):
            raise GestureModelError(f"expected a ({self._d},) feature vector, got {x.shape}")
        Y = x @ self._W - self._m
        a = ((Y * Y) @ self._S + self._c).reshape(self._gk)
        amax = a.max(axis=1)
        ll = amax + np.log(np.exp(a - amax[:, None]).sum(axis=1))
        best = int(ll.argmax())
        score = float(ll[best])
        if not score > (-np.inf if self.p0 is None else self.p0):  # NaN is rejected too
            return 0, score if np.isfinite(score) else -np.inf
        return int(self.labels_[best]), score

    def name(self, label: int) -> str:
        """The gesture's name ("" for 0 or unknown)."""
        return self.names.get(int(label), "")

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path, **meta: str) -> Path:
        """Write a portable ``.npz`` (no pickle); ``meta`` strings are stored alongside."""
        if self.p0 is None or not self.labels_.size:
            raise GestureModelError("cannot save an unfitted classifier (no models or no p0)")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        names = np.array([self.names.get(int(k), "") for k in self.labels_], dtype=str)
        keys = np.array(list(meta.keys()), dtype=str)
        vals = np.array([str(v) for v in meta.values()], dtype=str)
        with path.open("wb") as fh:
            np.savez(fh, format=np.array(FORMAT), labels=self.labels_, names=names,
                     p0=np.array(float(self.p0)), weights=self.weights_, means=self.means_,
                     precisions_cholesky=self.precisions_cholesky_,
                     meta_keys=keys, meta_values=vals)
        return path

    @classmethod
    def load(cls, path: str | Path) -> GestureClassifier:
        """Read a model written by ``save``; errors name the file and the field."""
        path = Path(path)
        if not path.is_file():
            raise GestureModelError(f"{path}: gesture model file not found")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as exc:
            raise GestureModelError(f"{path}: not a gesture model .npz ({exc})") from exc
        need = ("format", "labels", "names", "p0", "weights", "means", "precisions_cholesky")
        missing = [k for k in need if k not in data]
        if missing:
            raise GestureModelError(f"{path}: missing field(s) {', '.join(missing)}")
        if str(data["format"]) != FORMAT:
            raise GestureModelError(f"{path}: format {str(data['format'])!r}, expected {FORMAT!r}")
        p0 = float(data["p0"])
        if not np.isfinite(p0):
            raise GestureModelError(f"{path}: field p0 is not finite")
        labels = data["labels"].astype(int)
        names = {int(k): str(v) for k, v in zip(labels, data["names"], strict=True)}
        clf = cls(p0=p0, names=names)
        try:
            clf._set(labels, data["weights"].astype(float), data["means"].astype(float),
                     data["precisions_cholesky"].astype(float))
        except GestureModelError as exc:
            raise GestureModelError(f"{path}: {exc}") from exc
        clf.meta = dict(zip(data.get("meta_keys", []).tolist(),
                            data.get("meta_values", []).tolist(), strict=True))
        return clf
