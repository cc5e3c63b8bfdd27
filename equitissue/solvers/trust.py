"""Trust-region steps that use negative curvature (Steihaug-Toint CG).

Where the exact Hessian ``K`` of ``Pi`` is indefinite (compressed links,
sheets about to buckle, large shear) a PSD-projected Newton step ignores
the directions along which ``Pi`` curves downwards: near a ridge it crawls,
the residual growing for tens of iterations as the state slides off. Here
the step minimises the exact quadratic model

    m(s) = g.s + 1/2 s.K s        subject to |s|_M <= Delta

approximately by conjugate gradients on ``K`` preconditioned by a positive
definite factorisation ``M`` (the projected Hessian's, or any kept one),
stopping on the trust-region boundary where CG meets negative curvature
(Steihaug 1983; Toint 1981; Conn, Gould & Toint 2000, Algorithm 7.5.1). With
``M = K`` positive definite, the first CG iterate is the exact Newton step,
so the quadratic phase is Newton's. The radius follows the agreement
``rho`` of ``Pi``'s actual with the model's predicted decrease
(:class:`TrustRadius`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["SteihaugPath", "SteihaugResult", "TrustRadius", "model_decrease", "steihaug", "symmetric_operator"]


@dataclass
class SteihaugResult:
    """What :func:`steihaug` found.

    Attributes
    ----------
    step : ndarray (n,)
        The approximate model minimiser.
    reason : {"converged", "negative_curvature", "boundary", "max_iter"}
        Why CG stopped.
    iterations : int
        CG iterations (one product with ``K``, one solve with ``M`` each).
    m_norm : float
        ``|step|_M``.
    """

    step: np.ndarray
    reason: str
    iterations: int
    m_norm: float
    path: SteihaugPath | None = None

    @property
    def on_boundary(self) -> bool:
        """True if the step was cut at the trust-region boundary."""
        return self.reason in ("negative_curvature", "boundary")


class SteihaugPath:
    """The CG iterates of one :func:`steihaug` run, for a smaller radius at no cost.

    Steihaug's iterates do not depend on the radius: it only decides where
    the run stops (their M-norms grow monotonically, Conn, Gould & Toint
    2000, Theorem 7.5.1). The step for any radius up to the run's is found
    on the recorded path by the same tests and the same arithmetic as a new
    run, so after a rejected trial the shrunken region costs no products
    with ``K`` and no preconditioner solves.
    """

    def __init__(self, radius: float, start: np.ndarray) -> None:
        self.radius, self.start = radius, start
        self.legs: list[tuple] = []  # (d, alpha, zMz, zMd, dMd, kappa, zMz_next) per CG iteration
        self.end = "max_iter"  # why the recorded run stopped inside its region

    def add(self, d: np.ndarray, alpha: float, zMz: float, zMd: float, dMd: float, kappa: float,
            zMz_next: float) -> None:
        """Record one CG iteration (the direction and the recurrences' scalars).

        Parameters
        ----------
        d : ndarray (n,)
            The search direction (kept, not copied: CG makes a new one each iteration).
        alpha : float
            The step length along ``d`` (nan where the curvature was not positive).
        zMz, zMd, dMd : float
            ``|z|_M^2``, ``z.M d`` and ``|d|_M^2`` at the iteration's start.
        kappa : float
            The curvature ``d.K d``.
        zMz_next : float
            ``|z + alpha d|_M^2`` (inf where the curvature was not positive).
        """
        self.legs.append((d, alpha, zMz, zMd, dMd, kappa, zMz_next))

    def within(self, radius: float) -> SteihaugResult:
        """The :func:`steihaug` result for ``radius`` (at most the recorded run's).

        Parameters
        ----------
        radius : float
            The new radius (M-norm), ``<= self.radius``.

        Returns
        -------
        SteihaugResult
            Equal to a new run's, bit for bit.

        Raises
        ------
        ValueError
            ``radius`` exceeds the recorded run's.
        """
        if not radius <= self.radius:
            raise ValueError(f"radius {radius} exceeds the recorded run's {self.radius}")
        z = self.start
        for it, (d, alpha, zMz, zMd, dMd, kappa, zMz_next) in enumerate(self.legs, start=1):
            if kappa <= 0 or not np.isfinite(kappa):
                tau = _to_boundary(z, d, zMz, zMd, dMd, radius)
                return SteihaugResult(z + tau * d, "negative_curvature", it, radius, self)
            if zMz_next >= radius * radius:
                tau = _to_boundary(z, d, zMz, zMd, dMd, radius)
                return SteihaugResult(z + tau * d, "boundary", it, radius, self)
            z = z + alpha * d
        reason = self.end
        m_norm = float(np.sqrt(self.legs[-1][6])) if self.legs else 0.0
        return SteihaugResult(z, reason, len(self.legs), m_norm, self)


def symmetric_operator(K: sp.spmatrix, triangle: str) -> Callable[[np.ndarray], np.ndarray]:
    """``v -> K v`` for a matrix stored whole or as its lower triangle.

    Parameters
    ----------
    K : sparse matrix
        The stiffness matrix as assembled.
    triangle : {"full", "lower"}
        How it is stored (:class:`~.assembly.DofLayout`).

    Returns
    -------
    callable
    """
    if triangle == "full":
        return lambda v: K @ v
    upper, diag = K.T.tocsr(), K.diagonal()
    return lambda v: K @ v + upper @ v - diag * v


def _to_boundary(z: np.ndarray, d: np.ndarray, zMz: float, zMd: float, dMd: float, radius: float) -> float:
    """The ``tau >= 0`` with ``|z + tau d|_M = radius``."""
    disc = max(zMd * zMd + dMd * (radius * radius - zMz), 0.0)
    return (-zMd + np.sqrt(disc)) / dMd


def steihaug(matvec: Callable, precondition: Callable, g: np.ndarray, radius: float, rtol: float = 1e-8,
             max_iter: int = 200) -> SteihaugResult:
    """Minimise ``g.s + s.K s/2`` over ``|s|_M <= radius`` by truncated preconditioned CG.

    The M-norms of the iterates are carried by the recurrences of Conn,
    Gould & Toint (2000, section 7.5.1), so ``M`` is only ever solved with.

    Parameters
    ----------
    matvec : callable
        ``v -> K v``, the exact Hessian (may be indefinite).
    precondition : callable
        ``r -> M^-1 r`` for a symmetric positive definite ``M``.
    g : ndarray (n,)
        The gradient.
    radius : float
        Trust-region radius in the M-norm (``inf``: none; negative curvature then stops CG at the iterate so far).
    rtol : float, default 1e-8
        Stop when the model residual ``|g + K s|`` is below ``rtol |g|``.
    max_iter : int, default 200
        Most CG iterations.

    Returns
    -------
    SteihaugResult
    """
    z = np.zeros_like(g)
    r = g.copy()
    y = precondition(r)
    d = -y
    ry = float(r @ y)
    zMz = zMd = 0.0
    dMd = ry
    target = rtol * float(np.linalg.norm(g))
    path = SteihaugPath(radius, z)
    for it in range(1, max_iter + 1):
        Kd = matvec(d)
        kappa = float(d @ Kd)
        if kappa <= 0 or not np.isfinite(kappa):
            path.add(d, np.nan, zMz, zMd, dMd, kappa, np.inf)
            tau = _to_boundary(z, d, zMz, zMd, dMd, radius) if np.isfinite(radius) else 0.0  # unbounded: no boundary
            return SteihaugResult(z + tau * d, "negative_curvature", it, radius, path)
        alpha = ry / kappa
        zMz_next = zMz + 2 * alpha * zMd + alpha * alpha * dMd
        path.add(d, alpha, zMz, zMd, dMd, kappa, zMz_next)
        if zMz_next >= radius * radius:
            tau = _to_boundary(z, d, zMz, zMd, dMd, radius)
            return SteihaugResult(z + tau * d, "boundary", it, radius, path)
        z, zMz = z + alpha * d, zMz_next
        r = r + alpha * Kd
        if float(np.linalg.norm(r)) <= target:
            path.end = "converged"
            return SteihaugResult(z, "converged", it, float(np.sqrt(zMz)), path)
        y = precondition(r)
        ry_next = float(r @ y)
        beta = ry_next / ry
        zMd = beta * (zMd + alpha * dMd)
        dMd = ry_next + beta * beta * dMd
        d = -y + beta * d
        ry = ry_next
    return SteihaugResult(z, "max_iter", max_iter, float(np.sqrt(zMz)), path)


def model_decrease(matvec: Callable, g: np.ndarray, s: np.ndarray) -> float:
    """The model's change ``g.s + s.K s/2`` (negative for a decrease).

    Parameters
    ----------
    matvec : callable
        ``v -> K v``.
    g : ndarray (n,)
        The gradient.
    s : ndarray (n,)
        The step.

    Returns
    -------
    float
    """
    return float(g @ s + 0.5 * (s @ matvec(s)))


@dataclass
class TrustRadius:
    """The trust-region radius and its update by the agreement ``rho``.

    Standard rules (Nocedal & Wright 2006, Algorithm 4.1): shrink to a
    quarter of the step where ``rho < 1/4``, double where ``rho > 3/4`` and
    the step reached the boundary; a step is accepted where ``rho > eta``.

    Attributes
    ----------
    radius : float or None
        Current radius (M-norm); None until the first step sets it.
    eta : float
        Acceptance threshold on ``rho``.
    """

    radius: float | None = None
    eta: float = 1e-4

    def update(self, rho: float, m_norm: float, on_boundary: bool) -> bool:
        """Adapt the radius to ``rho``; True if the step is accepted.

        Parameters
        ----------
        rho : float
            Actual over predicted decrease of ``Pi`` (``nan`` counts as 0).
        m_norm : float
            M-norm of the step that was tried.
        on_boundary : bool
            Whether the step was cut at the boundary.

        Returns
        -------
        bool
        """
        rho = rho if np.isfinite(rho) else -np.inf
        if rho < 0.25:
            self.radius = 0.25 * m_norm
        elif rho > 0.75 and on_boundary:
            self.radius = 2.0 * self.radius
        return rho > self.eta
