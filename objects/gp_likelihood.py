"""The GP's negative log marginal likelihood (paper eq. 4) and the fit of λ, σ to it.

Torch does the linear algebra; the gradient in (log λ, log σ) is analytic (one Cholesky
inverse), with the autograd version kept as its reference (tests compare the two).
"""

from __future__ import annotations


def _torch():
    import torch  # deferred: only fitting needs torch

    return torch


def negative_log_marginal_likelihood(log_lam, log_sigma, X, y, noise):
    """Paper eq. (4) as a torch scalar; X (m,3), y (m,) residual targets, noise (m,)."""
    torch = _torch()
    lam2, sigma2 = torch.exp(2 * log_lam), torch.exp(2 * log_sigma)
    d2 = torch.cdist(X, X) ** 2
    K = lam2 * torch.exp(-d2 / sigma2) + torch.diag(noise ** 2)
    L = torch.linalg.cholesky(K)
    a = torch.cholesky_solve(y[:, None], L)
    return 0.5 * (y[:, None] * a).sum() + torch.log(torch.diagonal(L)).sum()


def nll_with_gradient(log_lam, log_sigma, d2, y, noise2):
    """Eq. (4) and its gradient in (log λ, log σ), analytically, without autograd.

    d2 (m, m) squared distances between the inputs, m²; y (m,) residual targets; noise2
    (m,) noise variances. Returns (scalar, (2,)) torch tensors. The gradient is
    ½ tr((K⁻¹ − ααᵀ) ∂K/∂θ), with ∂K/∂log λ = 2λ²E and ∂K/∂log σ = 2λ²E∘d2/σ²: one
    Cholesky inverse instead of autograd's backward pass through the factorisation."""
    torch = _torch()
    lam2, sigma2 = torch.exp(2 * log_lam), torch.exp(2 * log_sigma)
    KE = lam2 * torch.exp(-d2 / sigma2)  # the kernel part of K
    K = KE + torch.diag(noise2)
    L = torch.linalg.cholesky(K)
    a = torch.cholesky_solve(y[:, None], L)[:, 0]
    nll = 0.5 * (y @ a) + torch.log(torch.diagonal(L)).sum()
    WK = (torch.cholesky_inverse(L) - torch.outer(a, a)) * KE  # K, W symmetric: tr = Σ∘
    return nll, torch.stack([WK.sum(), (WK * d2).sum() / sigma2])


def optimise_hyperparameters(params, X, y, noise, bounds, max_iter: int = 30,
                             autograd: bool = False) -> int:
    """L-BFGS on params = (log λ, log σ) (2,) torch leaf, in place, from its current value.

    X (m, 3), y (m,) residual targets, noise (m,) std; ``bounds`` (lo, hi) from
    objects.gp_fit._log_bounds; ``autograd``: the gradient by autograd through the Cholesky
    factor (slower; kept as the reference). Returns the number of NLL evaluations."""
    torch = _torch()
    lo, hi = bounds
    opt = torch.optim.LBFGS([params], max_iter=max_iter,
                            line_search_fn="strong_wolfe")
    d2, noise2 = torch.cdist(X, X) ** 2, noise ** 2  # fixed while λ, σ move
    evaluations = 0

    def closure():
        nonlocal evaluations
        evaluations += 1
        opt.zero_grad()
        if autograd:
            c = params.clamp(lo, hi)
            loss = negative_log_marginal_likelihood(c[0], c[1], X, y, noise)
            loss.backward()
            return loss
        with torch.no_grad():
            c = params.clamp(lo, hi)
            loss, grad = nll_with_gradient(c[0], c[1], d2, y, noise2)
            # as autograd through clamp: no gradient where a parameter is held at a bound
            params.grad = torch.where((params >= lo) & (params <= hi), grad, 0.0)
        return loss

    opt.step(closure)
    with torch.no_grad():
        params.copy_(params.clamp(lo, hi))
    return evaluations
