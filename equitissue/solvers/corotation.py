"""Corotational positions of a Newton step: links turn with their particles instead of shearing.

A Newton step ``(dr, dtheta)`` is linear in the translations: a link whose
particles turn by an angle ``phi`` is stretched by ``phi^2 / 2`` of its
length, although the step meant to turn it. Where the bending modes are much
softer than stretching (plates and sheets with ``k1, k2 << k3``, eqs
``force`` and ``torque``), those spurious stretches dominate the energy of a
large step: a cantilever under a tip load then advances about one cell size
per iteration.

This module maps a step onto positions that keep what the step means: each
link vector ``e`` (particle A to B) gets the target

    ``e' = exp([w]x) (e + de - w x e)``,   ``w = (dtheta_A + dtheta_B) / 2``,

i.e. the step's deformation of the link ``de - w x e`` turned by the mean
rotation of its particles, and the positions are the least-squares fit
``min sum_l |x_B - x_A - e'_l|^2`` with the fixed coordinates held (one
sparse factorisation of the link graph's Laplacian per solve). To first order
``e' = e + de``, so the fit returns ``r + dr`` up to ``O(|step|^2)``: the
update has the Newton step as its tangent and Newton's quadratic convergence
is kept; only large rotations are bent onto arcs. Orientations move by the
exponential map as before (``docs/design.md``, section 1).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..mechanics.geometry import cross, rotate
from .linsolve import choose_solver, make_solver

__all__ = ["MIN_ROTATION", "Corotation", "largest_rotation"]

#: Steps whose largest particle rotation is below this (rad) keep the linear update
#: (the correction is of order ``phi^2``, far below any tolerance's effect).
MIN_ROTATION = 1e-3
#: Diagonal regularisation of the Laplacian's free block (fixes its rigid translations at zero correction).
_REGULARISATION = 1e-9


def largest_rotation(step: np.ndarray, p: int) -> float:
    """Largest rotation angle (rad) of any particle in a step.

    Parameters
    ----------
    step : ndarray (N, b)
        Per-particle increments: ``p`` translations, then the rotation vector's components.
    p : int
        Translations per particle.

    Returns
    -------
    float
        ``max_i |dtheta_i|`` (0 for no particles).
    """
    return float(np.sqrt((step[:, p:] ** 2).sum(axis=1)).max(initial=0.0))


class Corotation:
    """The corotational position update of one solve (module docstring).

    Parameters
    ----------
    links : ndarray (L, 2) of int
        The tissue's links (particles A, B).
    n_particles : int
        N.
    free : ndarray (N, p) of bool
        Which translation coordinates a step may move (fixed ones are held).
    planar : bool
        Unknowns ``(x, y, theta_z)`` per particle (rotations about z only).
    """

    def __init__(self, links: np.ndarray, n_particles: int, free: np.ndarray, planar: bool) -> None:
        self.links, self.planar = links, planar
        m = len(links)
        rows = np.r_[np.arange(m), np.arange(m)]
        self.incidence = sp.csr_matrix((np.r_[-np.ones(m), np.ones(m)], (rows, np.r_[links[:, 0], links[:, 1]])),
                                       shape=(m, n_particles))
        self.free = free
        self._factors: dict[bytes, tuple[np.ndarray, object]] = {}
        self._laplacian: sp.csc_matrix | None = None

    def _factor(self, column: np.ndarray) -> tuple[np.ndarray, object]:
        """Free indices of one coordinate and the factorisation of their Laplacian block."""
        idx = np.flatnonzero(column)
        if self._laplacian is None:
            self._laplacian = (self.incidence.T @ self.incidence).tocsc()
        lap = self._laplacian[idx][:, idx]
        block = (lap + _REGULARISATION * sp.identity(len(idx), format="csc")).tocsc()
        solver = make_solver(choose_solver(3 * len(idx)), len(idx))
        solver.factor(block)
        return idx, solver

    def link_rotations(self, step: np.ndarray, alpha: float) -> np.ndarray:
        """Mean rotation vector of each link's particles in the step ``alpha * step``.

        Parameters
        ----------
        step : ndarray (N, b)
            Translations and rotations per particle block (b = 3 planar, 6 otherwise).
        alpha : float
            Step length.

        Returns
        -------
        ndarray (L, 3)
            ``w = alpha (dtheta_A + dtheta_B) / 2`` (only z for planar steps).
        """
        a, b = self.links[:, 0], self.links[:, 1]
        if self.planar:
            w = np.zeros((len(a), 3))
            w[:, 2] = 0.5 * alpha * (step[a, 2] + step[b, 2])
            return w
        return 0.5 * alpha * (step[a, 3:] + step[b, 3:])

    def vectors(self, x: np.ndarray) -> np.ndarray:
        """Link differences ``x_B - x_A`` as 3-vectors (L, 3) from per-particle ``x`` (N, p)."""
        d = self.incidence @ x
        return d if d.shape[1] == 3 else np.hstack([d, np.zeros((len(d), 3 - d.shape[1]))])

    def deformation(self, positions: np.ndarray, dr: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The step's deformation of each link, its turn taken out.

        Parameters
        ----------
        positions : ndarray (N, p)
            Positions at the start of the step.
        dr : ndarray (N, p)
            The step's translations.
        w : ndarray (L, 3)
            The links' rotations (:meth:`link_rotations`).

        Returns
        -------
        ndarray (L, 3)
            ``de - w x e``.
        """
        return self.vectors(dr) - cross(w, self.vectors(positions))

    def correction(self, positions: np.ndarray, dr: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Correction ``c`` (N, p) such that ``positions + dr + c`` fits the turned links.

        Parameters
        ----------
        positions : ndarray (N, p)
            Positions at the start of the step (the solved coordinates).
        dr : ndarray (N, p)
            The step's translations (already scaled by the step length).
        w : ndarray (L, 3)
            The links' rotations (:meth:`link_rotations`).

        Returns
        -------
        ndarray (N, p)
            Zero on fixed coordinates.
        """
        e = self.vectors(positions)
        de = self.vectors(dr)
        target = rotate(w, e + de - cross(w, e))
        p = positions.shape[1]
        rhs = self.incidence.T @ (target - e - de)[:, :p]
        out = np.zeros_like(dr)
        for c in range(p):
            key = self.free[:, c].tobytes()
            if key not in self._factors:
                self._factors[key] = self._factor(self.free[:, c])
            idx, solver = self._factors[key]
            if len(idx):
                out[idx, c] = solver.solve(np.ascontiguousarray(rhs[idx, c]))
        return out
