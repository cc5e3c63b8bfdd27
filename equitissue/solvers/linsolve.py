"""Linear solvers for the Newton step: a declared protocol and a registry.

A backend is a small object with one job (in the spirit of scikit-sparse's
``Factor`` and pyamg's multilevel solvers); :class:`LinearSolver` declares
what the Newton solver uses:

``name``, ``triangle`` (``"lower"`` or ``"full"``: which part of the
symmetric matrix it reads), ``direct`` (a factorisation that chord steps
may reuse), ``definite`` (``factor`` succeeds only on positive definite
matrices, as a Cholesky does: its success proves a minimum to the stability
report; an LU's does not), ``analyses`` (symbolic analyses so far);
``factor(K, shift=0.0, pattern=None)``
    Prepare to solve with ``K + shift I`` (numeric factorisation or AMG
    set-up; ``pattern`` identifies the sparsity pattern, so that symbolic
    work can be kept while it is the same object); raise
    :class:`FactorizationError` if ``K`` is not positive definite or singular.
``solve(rhs, rtol)``
    Return ``x`` with ``(K + shift I) x = rhs``.
Optional: ``set_rigid_modes(V)`` (near-null-space vectors for iterative
solvers), ``report() -> dict`` (counters for ``result.stats``) and
``factor_indefinite(K, pattern) -> (solve, negative)``: a factorisation
that also works when ``K`` is indefinite, with the number of its negative
eigenvalues if the backend can tell (CHOLMOD's simplicial LDL', whose ``D``
has the inertia of ``K`` by Sylvester's law; SuperLU's LU, which cannot
tell: None). Newton uses it to follow a saddle and the stability report to
count unstable modes.

Built in: :class:`Cholmod` (supernodal CHOLMOD via scikit-sparse; the
symbolic analysis is kept while the sparsity pattern is unchanged),
:class:`AMG` (pyamg smoothed aggregation with rigid-body near-null-space
vectors, as a CG preconditioner) and :class:`SuperLU` (scipy; the fallback
when scikit-sparse is not installed). :func:`register` adds a backend under
a new name; ``equilibrate(..., linear_solver=name)`` then uses it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import EquitissueError

__all__ = [
    "AMG",
    "Cholmod",
    "FactorizationError",
    "LinearSolver",
    "SuperLU",
    "available_solvers",
    "choose_solver",
    "make_solver",
    "register",
]

log = logging.getLogger(__name__)

try:  # pragma: no cover - depends on the installation
    from sksparse import cholmod as _cholmod

    _CHOLMOD_ERROR = None
except ImportError as exc:  # pragma: no cover
    _cholmod = None
    _CHOLMOD_ERROR = str(exc)

#: Above this many unknowns ``linear_solver="auto"`` uses AMG instead of a
#: direct factorisation (CHOLMOD's factor of a 2D sheet grows like n log n;
#: see studies/BENCHMARKS.md for the measured memory).
AUTO_DIRECT_LIMIT = 2_000_000
#: Without CHOLMOD, SuperLU (no symmetric fill reduction, slower) is used up to here.
AUTO_SUPERLU_LIMIT = 200_000


class FactorizationError(EquitissueError):
    """The matrix is not positive definite, or singular, for this backend."""


@runtime_checkable
class LinearSolver(Protocol):
    """What the Newton solver needs of a linear-solver backend (module docstring)."""

    name: str
    triangle: str
    direct: bool
    definite: bool  # factor() succeeds only on positive definite matrices (a Cholesky: proves a minimum)
    analyses: int

    def factor(self, K: sp.csc_matrix, shift: float = 0.0, pattern: object = None) -> None:
        """Prepare to solve with ``K + shift I``; raise :class:`FactorizationError` on failure.

        Parameters
        ----------
        K : scipy.sparse.csc_matrix
            The stiffness matrix on the free unknowns (the ``triangle`` part is read).
        shift : float
            Diagonal shift (Levenberg-Marquardt damping), units of ``K``.
        pattern : object, optional
            Identifies the sparsity pattern: the same object, the same pattern.
        """

    def solve(self, rhs: np.ndarray, rtol: float = 0.0) -> np.ndarray:
        """``x`` with ``(K + shift I) x = rhs`` (``rtol``: relative tolerance of iterative solvers).

        Parameters
        ----------
        rhs : ndarray (n,) or (n, k)
            Right-hand side(s).
        rtol : float
            Relative residual tolerance (ignored by direct solvers).

        Returns
        -------
        ndarray
            The solution, shaped like ``rhs``.
        """


def _shifted(K: sp.spmatrix, shift: float) -> sp.spmatrix:
    return K if shift == 0.0 else (K + shift * sp.eye(K.shape[0], format="csc")).tocsc()


class Cholmod:
    """Supernodal Cholesky factorisation (CHOLMOD via scikit-sparse).

    Reads only the lower triangle. The symbolic analysis (fill-reducing
    ordering, supernodes) is computed once per ``pattern`` and reused.
    """

    name = "cholmod"
    triangle = "lower"
    direct = True
    definite = True

    def __init__(self) -> None:
        if _cholmod is None:
            raise EquitissueError(f"CHOLMOD is not available (scikit-sparse: {_CHOLMOD_ERROR})")
        self._factor = None
        self._pattern = None
        self._ldl = None
        self._ldl_pattern = None
        self.analyses = 0

    def factor_indefinite(self, K: sp.csc_matrix, pattern: object = None):
        """Simplicial LDL' of ``K`` (indefinite allowed; analysis kept per ``pattern``).

        Parameters
        ----------
        K : scipy.sparse.csc_matrix
            Lower triangle of a symmetric matrix.
        pattern : object, optional
            The layout (keeps the analysis while it is the same object).

        Returns
        -------
        solve : callable
            ``solve(rhs)``: ``K^-1 rhs``.
        negative : int
            Negative entries of ``D``: the number of negative eigenvalues of ``K``.

        Raises
        ------
        FactorizationError
            A zero pivot (``K`` singular).
        """
        if self._ldl is None or pattern is None or pattern is not self._ldl_pattern:
            self._ldl = _cholmod.analyze(K, mode="simplicial")
            self._ldl_pattern = pattern
            self.analyses += 1
        try:
            self._ldl.cholesky_inplace(K)
        except _cholmod.CholmodError as exc:
            raise FactorizationError(f"CHOLMOD LDL': {exc}") from None
        D = self._ldl.D()
        if not np.all(np.isfinite(D)) or np.any(D == 0):
            raise FactorizationError("CHOLMOD LDL': zero pivot (singular matrix)")
        return self._ldl, int((D < 0).sum())

    def factor(self, K: sp.csc_matrix, shift: float = 0.0, pattern: object = None) -> None:
        """Numeric Cholesky factorisation of ``K + shift I`` (symbolic analysis kept per ``pattern``).

        Parameters
        ----------
        K : scipy.sparse.csc_matrix
            Lower triangle of the stiffness matrix.
        shift : float
            Diagonal shift, units of ``K``.
        pattern : object, optional
            The layout the matrix was assembled on (keeps the analysis).

        Raises
        ------
        FactorizationError
            ``K + shift I`` is not positive definite.
        """
        if self._factor is None or pattern is None or pattern is not self._pattern:
            self._factor = _cholmod.analyze(K, mode="supernodal")
            self._pattern = pattern
            self.analyses += 1
        try:
            self._factor.cholesky_inplace(K, beta=shift)
        except _cholmod.CholmodNotPositiveDefiniteError as exc:
            raise FactorizationError(f"CHOLMOD: not positive definite ({exc})") from None

    def solve(self, rhs: np.ndarray, rtol: float = 0.0) -> np.ndarray:
        """Forward and back substitution with the factor.

        Parameters
        ----------
        rhs : ndarray (n,) or (n, k)
            Right-hand side(s).
        rtol : float
            Ignored (direct solve).

        Returns
        -------
        ndarray
            The solution.
        """
        return self._factor(rhs)


class SuperLU:
    """Sparse LU from scipy (SuperLU): works without scikit-sparse and on
    indefinite matrices (the Newton solver then checks for descent)."""

    name = "superlu"
    triangle = "full"
    direct = True
    definite = False  # an LU also factorises indefinite matrices

    def __init__(self) -> None:
        self._lu = None
        self.analyses = 0

    def factor_indefinite(self, K: sp.csc_matrix, pattern: object = None):
        """LU of ``K`` (works when indefinite; cannot count negative eigenvalues).

        Parameters
        ----------
        K : scipy.sparse.csc_matrix
            The whole symmetric matrix.
        pattern : object, optional
            Unused.

        Returns
        -------
        solve : callable
            ``solve(rhs)``: ``K^-1 rhs``.
        negative : None
            LU does not reveal the inertia.

        Raises
        ------
        FactorizationError
            The matrix is singular.
        """
        self.factor(K, 0.0, pattern)
        return self.solve, None

    def factor(self, K: sp.csc_matrix, shift: float = 0.0, pattern: object = None) -> None:
        """LU factorisation of ``K + shift I`` (symmetric mode, minimum-degree ordering).

        Parameters
        ----------
        K : scipy.sparse.csc_matrix
            The whole stiffness matrix.
        shift : float
            Diagonal shift, units of ``K``.
        pattern : object, optional
            Unused (SuperLU redoes its analysis every time).

        Raises
        ------
        FactorizationError
            The matrix is singular.
        """
        try:
            self._lu = spla.splu(_shifted(K, shift), permc_spec="MMD_AT_PLUS_A",
                                 diag_pivot_thresh=0.1, options={"SymmetricMode": True})
        except RuntimeError as exc:
            raise FactorizationError(f"SuperLU: {exc}") from None
        self.analyses += 1

    def solve(self, rhs: np.ndarray, rtol: float = 0.0) -> np.ndarray:
        """Solve with the LU factors.

        Parameters
        ----------
        rhs : ndarray (n,) or (n, k)
            Right-hand side(s).
        rtol : float
            Ignored (direct solve).

        Returns
        -------
        ndarray
            The solution.

        Raises
        ------
        FactorizationError
            The solution is not finite (singular matrix).
        """
        x = self._lu.solve(rhs)
        if not np.all(np.isfinite(x)):
            raise FactorizationError("SuperLU: solution is not finite (singular matrix)")
        return x


class AMG:
    """Conjugate gradients preconditioned by smoothed-aggregation AMG (pyamg),
    with the rigid-body modes of the particle blocks as near-null space.

    The AMG hierarchy is set up on the first matrix of a pattern and reused as
    the preconditioner for later matrices of the same pattern (Newton's
    Hessians change little between iterations); it is rebuilt when CG needs
    more than ``rebuild_iterations`` iterations or fails.

    Parameters
    ----------
    max_iter : int
        CG iteration cap per solve.
    rebuild_iterations : int
        Rebuild the hierarchy after a solve that needed more CG iterations.
    """

    name = "amg"
    triangle = "full"
    direct = False
    definite = False

    def __init__(self, max_iter: int = 1000, rebuild_iterations: int = 60) -> None:
        self.max_iter = max_iter
        self.rebuild_iterations = rebuild_iterations
        self.near_null_space: np.ndarray | None = None
        self.analyses = 0
        self.cg_iterations: list[int] = []
        self._ml = None
        self._pattern = None
        self._stale = False

    def _setup(self, A) -> None:
        import pyamg

        self._ml = pyamg.smoothed_aggregation_solver(
            A, B=self.near_null_space, symmetry="hermitian", strength=("symmetric", {"theta": 0.0}),
            smooth=("jacobi", {"omega": 4.0 / 3.0, "degree": 1}), max_coarse=500,
        )
        self._M = self._ml.aspreconditioner(cycle="V")
        self.analyses += 1
        self._stale = False

    def set_rigid_modes(self, V: np.ndarray) -> None:
        """Near-null-space vectors for the aggregation (the rigid-body modes).

        Parameters
        ----------
        V : ndarray (n, k)
            Rigid-body modes on the free unknowns.
        """
        self.near_null_space = V

    def report(self) -> dict:
        """Counters for ``result.stats``: the CG iterations of every solve.

        Returns
        -------
        dict
            ``{"cg_iterations": [...]}``.
        """
        return {"cg_iterations": list(self.cg_iterations)}

    def factor(self, K: sp.csc_matrix, shift: float = 0.0, pattern: object = None) -> None:
        """Set up (or reuse) the AMG hierarchy for ``K + shift I``.

        Parameters
        ----------
        K : scipy.sparse.csc_matrix
            The whole stiffness matrix.
        shift : float
            Diagonal shift, units of ``K``.
        pattern : object, optional
            The layout (the hierarchy is reused while it is the same).

        Raises
        ------
        FactorizationError
            A non-positive diagonal entry (not positive definite).
        """
        A = _shifted(K, shift).tocsr()
        if A.diagonal().min() <= 0:
            raise FactorizationError("AMG: non-positive diagonal (matrix not positive definite)")
        self._A = A
        if self._ml is None or pattern is None or pattern is not self._pattern or self._stale or shift:
            self._setup(A)
            self._pattern = pattern

    def solve(self, rhs: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
        """Preconditioned CG to relative residual ``rtol`` (one hierarchy rebuild on failure).

        Parameters
        ----------
        rhs : ndarray (n,)
            Right-hand side.
        rtol : float
            Relative residual asked for.

        Returns
        -------
        ndarray (n,)
            The solution.

        Raises
        ------
        FactorizationError
            CG did not reach ``max(10 rtol, 1e-8)`` (the matrix may be indefinite).
        """
        for attempt in range(2):
            count = [0]

            def tick(_x, count=count):
                count[0] += 1

            x, info = spla.cg(self._A, rhs, rtol=max(rtol, 1e-14), atol=0.0, maxiter=self.max_iter,
                              M=self._M, callback=tick)
            self.cg_iterations.append(count[0])
            achieved = np.linalg.norm(rhs - self._A @ x) / max(np.linalg.norm(rhs), 1e-300)
            ok = np.all(np.isfinite(x)) and achieved <= max(10 * rtol, 1e-8)
            if ok:
                self._stale = count[0] > self.rebuild_iterations
                return x
            if attempt == 0:
                self._setup(self._A)  # the reused hierarchy may be too stale: rebuild once
        raise FactorizationError(
            f"AMG-CG: relative residual {achieved:.2e} after {count[0]} iterations "
            f"(asked {rtol:.1e}); matrix may be indefinite"
        )


@dataclass(frozen=True)
class _Backend:
    factory: Callable[[], LinearSolver]
    available: Callable[[], str | None]


_REGISTRY: dict[str, _Backend] = {}


def register(name: str, factory: Callable[[], LinearSolver], *,
             available: Callable[[], str | None] | None = None, replace: bool = False) -> None:
    """Make a linear-solver backend available as ``linear_solver=name``.

    Parameters
    ----------
    name : str
        The name users pass to :func:`equitissue.equilibrate`.
    factory : callable
        ``factory() -> LinearSolver``: a new backend object (one per workspace).
    available : callable, optional
        ``available() -> None`` if usable, else the reason it is not (shown by
        ``equitissue info``); default always usable.
    replace : bool, default False
        Allow replacing an existing backend of that name.

    Raises
    ------
    ValueError
        ``name`` is ``"auto"`` or already registered (without ``replace``).
    """
    if name == "auto" or (name in _REGISTRY and not replace):
        raise ValueError(f"linear solver {name!r} is reserved or already registered")
    _REGISTRY[name] = _Backend(factory, available or (lambda: None))


register("cholmod", Cholmod,
         available=lambda: None if _cholmod is not None else f"scikit-sparse not importable: {_CHOLMOD_ERROR}")
register("amg", AMG)
register("superlu", SuperLU)


def available_solvers() -> dict[str, str | None]:
    """Every registered backend and whether it is usable.

    Returns
    -------
    dict
        ``name -> None`` if usable, else the reason it is not.
    """
    return {name: backend.available() for name, backend in _REGISTRY.items()}


def choose_solver(n_unknowns: int) -> str:
    """The backend ``linear_solver="auto"`` picks for ``n_unknowns``.

    CHOLMOD when installed and ``n_unknowns <= AUTO_DIRECT_LIMIT`` (the
    factor fits in memory on a 24 GB machine), AMG beyond; without CHOLMOD,
    SuperLU up to ``AUTO_SUPERLU_LIMIT`` and AMG beyond.

    Parameters
    ----------
    n_unknowns : int
        Free unknowns of the system.

    Returns
    -------
    str
        A registered backend name.
    """
    if _cholmod is not None:
        return "cholmod" if n_unknowns <= AUTO_DIRECT_LIMIT else "amg"
    return "superlu" if n_unknowns <= AUTO_SUPERLU_LIMIT else "amg"


def make_solver(name: str, n_unknowns: int) -> LinearSolver:
    """A new backend object by name.

    Parameters
    ----------
    name : str
        ``"auto"`` (:func:`choose_solver`) or a registered name.
    n_unknowns : int
        Free unknowns (for ``"auto"``).

    Returns
    -------
    LinearSolver

    Raises
    ------
    ValueError
        Unknown name (the message lists the registered ones).
    EquitissueError
        The backend is registered but not usable here (says why).
    """
    if name == "auto":
        name = choose_solver(n_unknowns)
    if name not in _REGISTRY:
        known = ", ".join(repr(k) for k in ("auto", *_REGISTRY))
        raise ValueError(f"linear_solver must be one of {known}, not {name!r}")
    return _REGISTRY[name].factory()
