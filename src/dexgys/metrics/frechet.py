"""Frechet distance between two Gaussians fitted to feature sets (the formula of FID, P-FID)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

# pytorch-fid's offset for covariances whose product has no finite square root.
SQRTM_EPS = 1e-6
# pytorch-fid's tolerance on the imaginary part of the diagonal of sqrtm's result.
IMAG_TOL = 1e-3


def feature_statistics(features: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Mean [D] and unbiased covariance [D, D] (float64) of a feature set [N, D], as pytorch-fid fits them."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2:
        raise ValueError(f"features must be [N, D], got shape {f.shape}")
    if f.shape[0] < 2:
        raise ValueError(f"a covariance needs at least 2 feature vectors, got {f.shape[0]}")
    return f.mean(axis=0), np.cov(f, rowvar=False).reshape(f.shape[1], f.shape[1])


def _sqrtm_product(sigma1: np.ndarray, sigma2: np.ndarray) -> np.ndarray | None:
    """sqrtm(sigma1 @ sigma2) with its negligible imaginary part dropped, or None when it is not usable."""
    covmean = scipy.linalg.sqrtm(sigma1 @ sigma2)
    if not np.isfinite(covmean).all():
        return None
    if np.iscomplexobj(covmean):
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=IMAG_TOL):
            return None
        covmean = covmean.real
    return covmean


def frechet_distance(
    mu1: ArrayLike, sigma1: ArrayLike, mu2: ArrayLike, sigma2: ArrayLike, eps: float = SQRTM_EPS
) -> float:
    """Frechet distance |mu1 - mu2|^2 + tr(S1 + S2 - 2 (S1 S2)^(1/2)) between two Gaussians (pytorch-fid's formula).

    As pytorch-fid: the matrix square root is scipy's `sqrtm`; when it is not finite (near-singular covariances),
    `eps` * I is added to both covariances and it is taken again; a tiny imaginary part (numerical) is dropped.
    Unlike pytorch-fid, a large imaginary part also triggers the `eps` retry before it is an error, because small
    feature sets (fewer grasps than feature dimensions) give rank-deficient covariances where that happens.
    """
    m1, m2 = np.atleast_1d(np.asarray(mu1, dtype=np.float64)), np.atleast_1d(np.asarray(mu2, dtype=np.float64))
    s1, s2 = np.atleast_2d(np.asarray(sigma1, dtype=np.float64)), np.atleast_2d(np.asarray(sigma2, dtype=np.float64))
    if m1.shape != m2.shape or s1.shape != s2.shape or s1.shape != (m1.size, m1.size):
        raise ValueError(f"mismatched statistics: mu {m1.shape} / {m2.shape}, sigma {s1.shape} / {s2.shape}")
    diff = m1 - m2
    covmean = _sqrtm_product(s1, s2)
    if covmean is None:
        offset = np.eye(s1.shape[0]) * eps
        covmean = _sqrtm_product(s1 + offset, s2 + offset)
        if covmean is None:
            raise ValueError(
                "the square root of the covariance product has a large imaginary part even with "
                f"eps={eps} added: the feature sets are too small or degenerate"
            )
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))
