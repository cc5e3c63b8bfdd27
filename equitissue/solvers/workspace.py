"""Solver state kept between :func:`equitissue.equilibrate` calls.

A :class:`Workspace` holds what depends only on the topology (sparsity
pattern, scatter map, the linear solver with CHOLMOD's symbolic analysis)
and, with ``reuse_factor``, the last numeric factorisation
(:class:`~equitissue.solvers.factor_memory.FactorMemory`): what makes repeated
solves (load series, plasticity events) cheap.
"""

from __future__ import annotations

import numpy as np

from .assembly import DofLayout
from .factor_memory import FactorMemory
from .linsolve import choose_solver, make_solver

__all__ = ["Workspace"]


class Workspace:
    """Solver state reused across :func:`equitissue.equilibrate` calls.

    Holds the sparsity pattern, scatter map and linear solver (with CHOLMOD's
    symbolic analysis) of the last solve. A later solve with the same
    particles, unknowns and solver reuses them; with ``pattern_links`` (a
    superset of the links, e.g. every candidate pair of a plasticity run)
    they also survive link insertions and removals, absent links
    contributing zeros. Zero-mode pins are applied by clamping rows and
    columns, so they do not change the pattern either.

    With ``reuse_factor`` (default) the direct solver's last factorisation
    is kept too and tried as a chord step (modified Newton;
    :mod:`equitissue.reuse`: the old factor corrected exactly for changed
    links by the Woodbury identity, improved by Broyden's update): within a
    solve once a Newton step has cut the residual at least tenfold (near the
    solution, where the Hessian barely changes), and at the start of the
    next solve. Newton refactorises as soon as a chord step fails to cut the
    residual by ``chord_contraction``; convergence is judged the same way
    either way. ``reuse_factor=False`` gives plain Newton (a factorisation
    every iteration).

    Parameters
    ----------
    pattern_links : ndarray (P, 2), optional
        Links to build the pattern on; default the tissue's own links.
    reuse_factor : bool
        Keep and reuse factorisations (direct solvers only; default True).
    chord_contraction : float
        A chord step is accepted if it multiplies the residual by at most this.
    stale_steps : bool
        Where more links changed since the kept factorisation than its
        Woodbury correction takes, precondition conjugate gradients on the
        exact Hessian with it for the solve's first Newton step instead of
        refactorising (default False; plasticity runs turn it on through
        ``PlasticityParams.stale_steps``).

    Attributes
    ----------
    builds, reuses : int
        How often a pattern was built / reused.
    memory : FactorMemory
        The kept factorisation (used with ``reuse_factor``).
    """

    def __init__(self, pattern_links: np.ndarray | None = None, reuse_factor: bool = True,
                 chord_contraction: float = 0.1, stale_steps: bool = False) -> None:
        self.pattern_links = None if pattern_links is None else np.asarray(pattern_links, dtype=np.int64)
        self.reuse_factor = bool(reuse_factor)
        self.chord_contraction = float(chord_contraction)
        self.stale_steps = bool(stale_steps)
        self.memory = FactorMemory()
        self.layout: DofLayout | None = None
        self.solver = None
        self._key = None
        self.builds = 0
        self.reuses = 0

    def prepare(self, tissue, planar: bool, free: np.ndarray, linear_solver: str):
        """Layout and solver for this tissue and set of unknowns.

        Reuses the kept pattern and solver when the particles, unknowns,
        solver and (without ``pattern_links``) the links are unchanged;
        otherwise builds new ones and forgets the kept factorisation.

        Parameters
        ----------
        tissue : Tissue
            The tissue about to be solved.
        planar : bool
            Planar unknowns ``(x, y, theta_z)`` (True) or all six per particle.
        free : ndarray (N, b) of bool
            Which unknowns are free (not fixed by the loads).
        linear_solver : {"auto", "cholmod", "amg", "superlu"}
            As in :func:`equitissue.equilibrate`; ``"auto"`` chooses by the
            number of free unknowns.

        Returns
        -------
        layout : DofLayout
            The sparsity pattern and scatter map, bound to ``tissue.links``.
        solver
            The linear solver (holding CHOLMOD's symbolic analysis if any).

        Raises
        ------
        ValueError
            ``linear_solver`` is not a known solver name.
        """
        name = linear_solver if linear_solver != "auto" else choose_solver(int(free.sum()))
        own = None if self.pattern_links is not None else hash(tissue.links.tobytes())
        key = (tissue.n_particles, planar, free.tobytes(), name, own)
        if key == self._key:
            try:
                self.layout.bind(tissue.links)
                self.reuses += 1
                return self.layout, self.solver
            except KeyError:
                pass
        self.solver = make_solver(name, int(free.sum()))
        self.layout = DofLayout(tissue.n_particles, tissue.links, planar, free, self.solver.triangle,
                                pattern_links=self.pattern_links)
        self._key = key
        self.builds += 1
        self.memory.forget()
        self.memory.apply_pending(self.layout, self.solver)
        return self.layout, self.solver


