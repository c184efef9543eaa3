"""The GP posterior for fixed hyperparameters, grown a block of training inputs at a time:
Cholesky factor of K + B and the posterior variance (6) of every cloud point."""

from __future__ import annotations


def _torch():
    import torch  # deferred: only fitting needs torch

    return torch


def _kernel(A, B, lam2: float, sigma2: float):
    """k(A, B) = λ² exp(−‖a − b‖² / σ²) for A (n, 3), B (k, 3) torch → (n, k)."""
    torch = _torch()
    return lam2 * torch.exp(-torch.cdist(A, B) ** 2 / sigma2)


class IncrementalPosterior:
    """Cholesky factor L of K + B over the training inputs, and the posterior variance (6)
    of every cloud point, for fixed λ, σ; training rows are appended in blocks.

    Keeps V = L⁻¹ k(X, P) (m, N): appending b inputs adds b rows to L and to V, and the
    variance of each cloud point drops by the squared norms of V's new rows."""

    def __init__(self, cloud, X, noise, lam: float, sigma: float, capacity: int = 0):
        """cloud (N, 3), X (m, 3), noise (m,) std, all float64 torch; λ, σ in g units, m.
        ``capacity``: the most rows expected, so V's buffer is allocated once."""
        torch = _torch()
        self.cloud, self.lam2, self.sigma2 = cloud, float(lam) ** 2, float(sigma) ** 2
        self.X = X
        K = _kernel(X, X, self.lam2, self.sigma2) + torch.diag(noise ** 2)
        self.L = torch.linalg.cholesky(K)
        self._V = torch.empty(max(capacity, len(X)), len(cloud), dtype=torch.float64,
                              device=cloud.device)
        self._V[:len(X)] = torch.linalg.solve_triangular(
            self.L, _kernel(X, cloud, self.lam2, self.sigma2), upper=False)
        self.var = self.lam2 - (self._V[:len(X)] ** 2).sum(0)  # (N,)

    def __len__(self) -> int:
        return len(self.X)

    def append(self, Xb, noise_b) -> None:
        """Add training inputs Xb (b, 3) with noise std noise_b (b,): O(b·m·(m + N))."""
        torch = _torch()
        m, b = len(self.X), len(Xb)
        if m + b > len(self._V):  # past the capacity: grow the buffer (a copy)
            grown = torch.empty(2 * (m + b), len(self.cloud), dtype=torch.float64,
                                device=self.cloud.device)
            grown[:m] = self._V[:m]
            self._V = grown
        # [[L, 0], [C, D]] factors [[K, k], [kᵀ, Kbb]] with C = (L⁻¹k)ᵀ, D Dᵀ = Kbb − C Cᵀ
        C = torch.linalg.solve_triangular(self.L, _kernel(self.X, Xb, self.lam2, self.sigma2),
                                          upper=False).T
        Kbb = _kernel(Xb, Xb, self.lam2, self.sigma2) + torch.diag(noise_b ** 2)
        D = torch.linalg.cholesky(Kbb - C @ C.T)
        L = torch.zeros(m + b, m + b, dtype=torch.float64, device=self.cloud.device)
        L[:m, :m], L[m:, :m], L[m:, m:] = self.L, C, D
        # the new rows of L⁻¹k*: D⁻¹ (k(Xb, P) − C V)
        Vb = torch.linalg.solve_triangular(
            D, _kernel(Xb, self.cloud, self.lam2, self.sigma2) - C @ self._V[:m], upper=False)
        self._V[m:m + b] = Vb
        self.var = self.var - (Vb ** 2).sum(0)
        self.L, self.X = L, torch.cat([self.X, Xb])

    def alpha(self, y):
        """(K + B)⁻¹ y for y (m,) torch → (m,)."""
        torch = _torch()
        return torch.cholesky_solve(y[:, None], self.L)[:, 0]
