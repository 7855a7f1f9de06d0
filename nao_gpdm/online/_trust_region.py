"""The small dense algebra of the online filter's Newton solver, in plain Python.

The inference objective lives in d = 3 dimensions, where a numpy call costs more
than the arithmetic, so the Cholesky solve and the trust-region subproblem are
written out on lists.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["all_finite", "solve_spd", "trust_region_step"]


def solve_spd(H: list[list[float]], g: list[float], shift: float) -> list[float] | None:
    """Solve ``(H + shift I) p = -g`` by Cholesky in plain Python (d is tiny, and a
    numpy call costs more than the arithmetic); None if not positive definite."""
    if len(g) == 3:
        return solve_spd3(H, g, shift)
    d = len(g)
    L = [[0.0] * d for _ in range(d)]
    for i in range(d):
        for j in range(i + 1):
            acc = H[i][j] + (shift if i == j else 0.0)
            for k in range(j):
                acc -= L[i][k] * L[j][k]
            if i == j:
                if not acc > 0.0:  # also catches NaN
                    return None
                L[i][i] = math.sqrt(acc)
            else:
                L[i][j] = acc / L[j][j]
    y = [0.0] * d
    for i in range(d):
        acc = -g[i]
        for k in range(i):
            acc -= L[i][k] * y[k]
        y[i] = acc / L[i][i]
    p = [0.0] * d
    for i in reversed(range(d)):
        acc = y[i]
        for k in range(i + 1, d):
            acc -= L[k][i] * p[k]
        p[i] = acc / L[i][i]
    return p


def solve_spd3(H: list[list[float]], g: list[float], shift: float) -> list[float] | None:
    """:func:`solve_spd` unrolled for d = 3 (the paper's latent dimension)."""
    (h00, h01, h02), (_, h11, h12), (_, _, h22) = H
    a = h00 + shift
    if not a > 0.0:  # also catches NaN
        return None
    l00 = math.sqrt(a)
    l10, l20 = h01 / l00, h02 / l00
    a = h11 + shift - l10 * l10
    if not a > 0.0:
        return None
    l11 = math.sqrt(a)
    l21 = (h12 - l20 * l10) / l11
    a = h22 + shift - l20 * l20 - l21 * l21
    if not a > 0.0:
        return None
    l22 = math.sqrt(a)
    y0 = -g[0] / l00
    y1 = (-g[1] - l10 * y0) / l11
    y2 = (-g[2] - l20 * y0 - l21 * y1) / l22
    p2 = y2 / l22
    p1 = (y1 - l21 * p2) / l11
    p0 = (y0 - l10 * p1 - l20 * p2) / l00
    return [p0, p1, p2]


def trust_region_step(H: list[list[float]], g: list[float], radius: float) -> list[float]:
    """argmin_p g.p + p^T H p / 2 subject to |p| <= radius (the 3-D subproblem solved
    exactly): the Newton step if it is inside, else p(lam) = -(H + lam I)^-1 g with
    |p(lam)| = radius and lam > -min eig(H)."""
    mu, Q = np.linalg.eigh(np.array(H))
    c = (Q.T @ np.array(g)).tolist()
    mu = mu.tolist()
    d = len(mu)

    def norm(lam: float) -> float:
        return math.sqrt(sum((c[i] / (mu[i] + lam)) ** 2 for i in range(d)))

    lo = max(0.0, -mu[0])
    scale = max(abs(mu[0]), abs(mu[-1]), 1e-300)
    if mu[0] > 0.0 and norm(0.0) <= radius:
        coeff = [-c[i] / mu[i] for i in range(d)]
    elif abs(c[0]) > 1e-12 * math.sqrt(sum(v * v for v in c)) and norm(lo + 1e-12 * scale) > radius:
        # Newton on phi(lam) = 1 / |p(lam)| - 1 / radius, almost linear in lam; from
        # |p| > radius it increases lam monotonically to the root (More-Sorensen).
        lam = lo + 1e-12 * scale
        for _ in range(60):
            size = norm(lam)
            slope = sum(c[i] ** 2 / (mu[i] + lam) ** 3 for i in range(d)) / size**3
            step = (1.0 / size - 1.0 / radius) / slope
            lam -= step
            if abs(step) <= 1e-13 * max(lam, 1e-300):
                break
        coeff = [-c[i] / (mu[i] + lam) for i in range(d)]
    else:
        # hard case: the lowest eigen-direction carries (almost) no gradient; move
        # along it to the boundary
        coeff = [0.0] + [-c[i] / (mu[i] + lo) for i in range(1, d)]
        rest = radius**2 - sum(v * v for v in coeff)
        coeff[0] = math.copysign(math.sqrt(max(rest, 0.0)), -c[0] if c[0] else 1.0)
    return (Q @ np.array(coeff)).tolist()


def all_finite(g: list[float], H: list[list[float]] | None) -> bool:
    total = sum(g) + (0.0 if H is None else sum(sum(row) for row in H))
    return math.isfinite(total)
