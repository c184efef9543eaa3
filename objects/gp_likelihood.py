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
    """L-BFGS-B on params = (log λ, log σ) (2,) torch tensor, in place, from its current value.

    X (m, 3), y (m,) residual targets, noise (m,) std; ``bounds`` (lo, hi) from
    objects.gp_fit._log_bounds; ``autograd``: the gradient by autograd through the Cholesky
    factor (slower; kept as the reference). Returns the number of NLL evaluations.

    scipy's L-BFGS-B rather than torch.optim.LBFGS: it keeps the bounds itself (no clamp),
    and torch's optimiser imports torch._dynamo on first use, 5.6 s of a 13 s fit of the
    mustard bottle's 16k-face scan (cProfile, this machine)."""
    from scipy.optimize import minimize

    torch = _torch()
    lo, hi = bounds
    d2, noise2 = torch.cdist(X, X) ** 2, noise ** 2  # fixed while λ, σ move
    evaluations = 0

    def fun(v):
        nonlocal evaluations
        evaluations += 1
        t = torch.as_tensor(v, dtype=params.dtype, device=params.device)
        if autograd:
            t = t.clone().requires_grad_(True)
            loss = negative_log_marginal_likelihood(t[0], t[1], X, y, noise)
            loss.backward()
            return float(loss.detach()), t.grad.cpu().numpy().astype(float)
        with torch.no_grad():
            loss, grad = nll_with_gradient(t[0], t[1], d2, y, noise2)
        return float(loss), grad.cpu().numpy().astype(float)

    with torch.no_grad():
        x0 = torch.maximum(torch.minimum(params.detach(), hi), lo).cpu().numpy()
    res = minimize(fun, x0, jac=True, method="L-BFGS-B",
                   bounds=list(zip(lo.cpu().tolist(), hi.cpu().tolist())),
                   options={"maxiter": max_iter})
    with torch.no_grad():
        params.copy_(torch.as_tensor(res.x, dtype=params.dtype, device=params.device))
    return evaluations
