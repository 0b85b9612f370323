"""The uncertainty of a least-squares fit: the Newey-West (HAC) sandwich covariance."""

from __future__ import annotations

import numpy as np

Z95 = 1.959963984540054


def hac_bandwidth(scores: np.ndarray, cutoff: float = 0.05) -> int:
    """Lags of the Newey-West window: the first lag where every score component's
    autocorrelation has fallen below ``cutoff``, at least 1 and at most a quarter of the trace."""
    n = scores.shape[0]
    g = scores - scores.mean(axis=0)
    var = np.sum(g * g, axis=0)
    live = var > 0
    if not live.any():
        return 1
    kmax = max(1, n // 4)
    for k in range(1, kmax):
        acf = np.sum(g[k:, live] * g[:-k, live], axis=0) / var[live]
        if np.all(np.abs(acf) < cutoff):
            return k
    return kmax


def sandwich(J: np.ndarray, r: np.ndarray, n_t: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(HAC covariance, Laplace covariance, bandwidth) of the parameters of a least-squares fit.

    ``J`` (N*C, p) and ``r`` (N*C,) are time-major: ``n_t`` time samples of C channels.
    """
    p = J.shape[1]
    H = J.T @ J
    Hi = np.linalg.pinv(H)
    dof = max(1, r.size - p)
    laplace = (r @ r / dof) * Hi
    g = (J * r[:, None]).reshape(n_t, -1, p).sum(axis=1)  # the score, per time sample
    K = hac_bandwidth(g)
    M = g.T @ g
    for k in range(1, K + 1):
        G = g[k:].T @ g[:-k]
        M += (1 - k / (K + 1)) * (G + G.T)
    M *= r.size / dof  # the small-sample correction of s^2
    return Hi @ M @ Hi, laplace, K
