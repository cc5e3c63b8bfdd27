"""Stability of an equilibrium, and leaving a saddle of ``Pi``.

An equilibrium is stable when it is a minimum of ``Pi``: the stiffness
matrix (the Hessian of ``Pi`` on the solved unknowns, rigid zero modes of the
gauge removed) is positive definite. :func:`check_stability` proves that by a
successful Cholesky factorisation at the state (one numeric factorisation,
whose symbolic analysis a :class:`~.workspace.Workspace` keeps); when it fails
it counts the negative eigenvalues by CHOLMOD's LDL' (Sylvester's law of
inertia), by dense eigenvalues for small systems, or by Lanczos. The lowest
eigenvalue and its mode are computed when first asked for (shift-invert
Lanczos with the factorisation where there is one). Every free component's
``rotation_stiffness`` under the dead loads is reported: negative means the
loads would turn it around (a compressed free body).

Leaving a saddle: a step along the stiffness matrix's lowest mode.

Newton stalls next to a saddle of the potential ``Pi`` (a compressed chain
about to buckle: the exact Hessian is indefinite, and the PSD-projected one
that Newton factorises hides the unstable direction). A step along the
eigenvector of the lowest, negative, eigenvalue of the stiffness matrix,
signed and sized to lower ``Pi``, puts the state on the downhill side, from
where Newton can make progress again. The plasticity layer tries it before continuation
when a re-equilibration after an event stalls
(:mod:`equitissue.plasticity.reequilibrate`). The step is deterministic
(Lanczos from a fixed start vector), so runs stay bit-reproducible. Design
notes: ``docs/design.md``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackError, LinearOperator, eigsh, lobpcg

from ..errors import require_tissue
from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.paper_form import energy
from ..tissue import Tissue
from . import dofs
from .linsolve import FactorizationError

__all__ = ["Stability", "check_stability", "escape_step", "negative_curvature_step"]

#: Systems up to this many unknowns count negative eigenvalues densely when LDL' is not available.
DENSE_LIMIT = 3000


class Stability:
    """Whether an equilibrium is a minimum of ``Pi``, and how it fails to be one.

    Attributes
    ----------
    stable : bool or None
        True: a minimum (the stiffness matrix on the solved unknowns is
        positive definite); False: a saddle or maximum; None: not assessed.
    negative_modes : int or None
        Number of negative eigenvalues (None if only the sign is known).
    zero_modes : int
        Rigid zero modes of the gauge excluded (pinned unknowns).
    method : str
        ``"cholesky"`` (positive definite by a successful factorisation),
        ``"ldl"`` (inertia of CHOLMOD's LDL'), ``"dense"``, ``"lanczos"``.
    rotation_stiffness : list of ndarray (k, k)
        For each connected component free to move, the stiffness its dead
        loads give its rigid rotations about its centroid (about e_z in a
        planar scene; ``F0 d0`` per rad^2); a negative eigenvalue means the
        loads would turn it around.
    message : str
        What the report found, and the remedy when not stable.
    lowest_eigenvalue : float
        Lowest eigenvalue of the stiffness matrix (``k3``-units per unknown
        pair), computed on first access.
    mode : ndarray (N, b)
        Its eigenvector per particle block (translations, rotations; b = 3
        planar, 6 otherwise), computed on first access.
    """

    def __init__(self, stable, negative_modes, zero_modes, method, rotation_stiffness, message,
                 lowest=None) -> None:
        self.stable, self.negative_modes, self.zero_modes = stable, negative_modes, zero_modes
        self.method, self.rotation_stiffness, self.message = method, rotation_stiffness, message
        self._lowest = lowest
        self._cached = None

    def _eigenpair(self) -> tuple[float, np.ndarray]:
        if self._cached is None:
            self._cached = self._lowest()
        return self._cached

    @property
    def lowest_eigenvalue(self) -> float:
        """Lowest eigenvalue of the stiffness matrix (computed on first access)."""
        return self._eigenpair()[0]

    @property
    def mode(self) -> np.ndarray:
        """Eigenvector of the lowest eigenvalue, (N, b) per particle block (computed on first access)."""
        return self._eigenpair()[1]

    def __repr__(self) -> str:
        return (f"Stability(stable={self.stable}, negative_modes={self.negative_modes}, "
                f"zero_modes={self.zero_modes}, method={self.method!r})")


def check_stability(tissue: Tissue, loads: Loads | None = None, *, planar: bool | None = None,
                    workspace=None, linear_solver: str = "auto") -> Stability:
    """Assess whether ``tissue`` (an equilibrium under ``loads``) is a minimum of ``Pi``.

    Parameters
    ----------
    tissue : Tissue
        The state (normally a converged equilibrium).
    loads : Loads, optional
        Loads and constraints (constraints remove unknowns, anchors add ``k0``).
    planar : bool, optional
        Assess on the planar unknowns ``(x, y, theta_z)`` (in-plane stability
        only) or all six; default: planar if the scene is.
    workspace : Workspace, optional
        Reused pattern and solver; its kept factorisation becomes the one at
        this state (what the next solve's chord steps start from).
    linear_solver : str
        Backend for the factorisation (``"auto"`` as in :func:`equitissue.equilibrate`).

    Returns
    -------
    Stability
    """
    require_tissue(tissue, "check_stability")
    from ..mechanics.law import optional_terms_needed
    from ..mechanics.terms import link_terms
    from .workspace import Workspace

    loads = Loads(tissue) if loads is None else loads
    tissue = loads.applied_to(tissue)  # rest lengths times Loads.rest_scale, if set
    planar = dofs.is_planar(tissue, loads) if planar is None else planar
    free = dofs.free_unknowns(loads, tissue.n_particles, planar)
    pins, _ = dofs.zero_mode_pins(tissue, loads, planar, free)
    ws = Workspace() if workspace is None else workspace
    layout, solver = ws.prepare(tissue, planar, free, linear_solver)
    clamp = layout.index[np.flatnonzero(pins.ravel())]
    H = link_terms(tissue, planar=planar, twist=(not planar) and optional_terms_needed(tissue), order=2).H
    diag = None
    if loads.has_anchors:
        diag = np.zeros(free.shape)
        diag[:, : 2 if planar else 3] = loads.anchor_stiffness[:, None]
    K = layout.matrix(H, diag, clamp)
    rot = _rotation_stiffness(tissue, loads, planar)
    n_zero = int(pins.sum())
    unpinned = _Unpinned(layout, H, diag, lambda: _zero_mode_basis(tissue, loads, planar, layout))
    return _assess(K, unpinned, solver, ws, (clamp, tissue), rot, n_zero)


class _Unpinned:
    """The stiffness matrix without the pins (full, symmetric) and an orthonormal
    basis of its rigid zero modes: what the lowest eigenpair is computed on.
    Both are built on first use (only when the lowest eigenpair is asked for)."""

    def __init__(self, layout, H, diag, zero_modes) -> None:
        self.layout, self._H, self._diag, self._zero_modes = layout, H, diag, zero_modes
        self._K = self._V = None

    @property
    def K(self):
        if self._K is None:
            K = self.layout.matrix(self._H, self._diag)
            self._K = K if self.layout.triangle == "full" else (K + K.T - sp.diags(K.diagonal())).tocsc()
        return self._K

    @property
    def V(self) -> np.ndarray:
        if self._V is None:
            self._V = self._zero_modes()
        return self._V

    def deflated_dense(self) -> np.ndarray:
        """Dense matrix with the zero modes lifted above the spectrum."""
        A = self.K.toarray()
        if self.V.shape[1]:
            A += 10.0 * float(np.abs(A).sum(axis=1).max()) * (self.V @ self.V.T)
        return A


def _zero_mode_basis(tissue, loads, planar: bool, layout) -> np.ndarray:
    """Orthonormal basis (n_free, j) of the rigid zero modes (:func:`dofs.gauge_motions`) on the free unknowns."""
    b = layout.b
    cols = []
    for members, T in dofs.gauge_motions(tissue, loads, planar):
        modes = dofs.rigid_modes(tissue.positions[members], planar).reshape(len(members) * b, -1) @ T
        full = np.zeros((tissue.n_particles * b, modes.shape[1]))
        rows = (members[:, None] * b + np.arange(b)).ravel()
        full[rows] = modes
        cols.append(full[layout.free.ravel()])
    if not cols:
        return np.zeros((layout.n_free, 0))
    q, _ = np.linalg.qr(np.concatenate(cols, axis=1))
    return q


def _assess(K, unpinned: _Unpinned, solver, ws, record, rot, n_zero: int) -> Stability:
    """Cholesky first, then inertia by LDL', dense eigenvalues or Lanczos."""
    layout = unpinned.layout
    if getattr(solver, "definite", False):  # only a Cholesky's success proves positive definiteness
        try:
            solver.factor(K, 0.0, pattern=layout)
            ws.memory.record(layout, record[0], record[1], K, 0.0)
            return Stability(True, 0, n_zero, "cholesky", rot,
                             "stable: the stiffness matrix is positive definite",
                             _lowest_positive(unpinned, solver.solve))
        except FactorizationError:
            ws.memory.forget()
    negative, method = None, "lanczos"
    if not getattr(solver, "direct", False) and layout.n_free > DENSE_LIMIT:
        return Stability(None, None, n_zero, "none", rot, "not assessed: the linear solver has no factorisation "
                         "to prove definiteness with; check_stability(..., linear_solver='cholmod')", _lowest(unpinned))
    if hasattr(solver, "factor_indefinite"):
        try:
            _, negative = solver.factor_indefinite(K, pattern=layout)
            method = "ldl"
        except FactorizationError:
            negative = None
    if negative is None and layout.n_free <= DENSE_LIMIT:  # no inertia from the backend
        w = np.linalg.eigvalsh(unpinned.deflated_dense())
        negative, method = int((w < -1e-10 * max(abs(w).max(), 1.0)).sum()), "dense"
    lowest = _lowest(unpinned)
    if negative is None:
        negative = None if lowest()[0] < 0 else 0
    stable = negative == 0 if negative is not None else False
    return Stability(stable, negative, n_zero, method, rot, _message(stable, negative, rot), lowest)


def _message(stable: bool, negative: int | None, rot: list[np.ndarray]) -> str:
    if stable:
        return "stable: no negative eigenvalue"
    count = "" if negative is None else f" ({negative} unstable mode{'s' * (negative != 1)})"
    turning = [float(np.linalg.eigvalsh(S).min()) for S in rot if len(S) and np.linalg.eigvalsh(S).min() < 0]
    if turning:
        return (f"a saddle{count}: dead compressive loads on a free body (rigid-rotation stiffness "
                f"{min(turning):.3g} < 0: the loads would turn it around); hold it by displacement control "
                "(scenes.stretch with strain < 0) or clamps (scenes.clamp), or ask for a minimum with "
                "equilibrate(..., stable=True)")
    return f"a saddle{count}: equilibrate(..., stable=True) steps off it along the unstable modes to a minimum"


def _lowest_positive(unpinned: _Unpinned, solve):
    """Lazy lowest eigenpair of a positive definite stiffness matrix, zero modes excluded:
    LOBPCG constrained orthogonal to them, preconditioned by the factorisation."""
    def lowest() -> tuple[float, np.ndarray]:
        n = unpinned.K.shape[0]
        if n <= DENSE_LIMIT:
            return _dense_lowest(unpinned)
        M = LinearOperator((n, n), matvec=lambda x: np.asarray(solve(x)).ravel(), dtype=float)
        x0 = np.random.default_rng(0).standard_normal((n, 1))
        Y = unpinned.V if unpinned.V.shape[1] else None
        w, v = lobpcg(unpinned.K, x0, M=M, Y=Y, largest=False, tol=1e-8, maxiter=200)
        return float(w[0]), unpinned.layout.expand(v[:, 0])
    return lowest


def _lowest(unpinned: _Unpinned):
    """Lazy lowest eigenpair of an indefinite stiffness matrix (dense, or Lanczos smallest algebraic)."""
    def lowest() -> tuple[float, np.ndarray]:
        n = unpinned.K.shape[0]
        if n <= DENSE_LIMIT:
            return _dense_lowest(unpinned)
        lam, vec = eigsh(unpinned.K, k=1, which="SA", v0=np.full(n, 1.0 / math.sqrt(n)), tol=1e-8,
                         maxiter=max(1000, 20 * n))
        return float(lam[0]), unpinned.layout.expand(vec[:, 0])
    return lowest


def _dense_lowest(unpinned: _Unpinned) -> tuple[float, np.ndarray]:
    w, v = np.linalg.eigh(unpinned.deflated_dense())
    return float(w[0]), unpinned.layout.expand(v[:, 0])


def _rotation_stiffness(tissue: Tissue, loads: Loads, planar: bool) -> list[np.ndarray]:
    """Load stiffness of the rigid rotations of each component free to move (:func:`dofs.rotation_stiffness`)."""
    held = (loads.anchor_stiffness > 0) | ~loads.free_translation.all(axis=1) | ~loads.free_rotation.all(axis=1)
    axes = np.array([[0.0], [0.0], [1.0]]) if planar else np.eye(3)
    out = []
    for members in dofs._components(tissue):
        if held[members].any() or len(members) < 2:
            continue
        out.append(dofs.rotation_stiffness(tissue.positions[members], loads.forces[members], axes))
    return out

def negative_curvature_step(tissue: Tissue, loads: Loads | None, size: float = 0.1) -> Tissue | None:
    """Move off a saddle of ``Pi`` along the lowest-eigenvalue mode of the stiffness matrix.

    A step along the eigenvector of the lowest (negative) eigenvalue of the
    stiffness matrix, signed and sized (largest particle displacement
    ``size``, else ``size/3``, ``3 size``) to lower ``Pi``.

    Newton stalls next to a saddle (a compressed chain about to buckle: the
    exact Hessian is indefinite, the PSD-projected one hides the unstable
    direction). Deterministic (Lanczos from a fixed start vector). Returns the
    moved tissue, or None when the Hessian has no negative eigenvalue or no
    step lowers ``Pi``.

    Parameters
    ----------
    tissue : Tissue
        The stalled state (not modified).
    loads : Loads or None
        The loads (constraints remove unknowns; forces and anchors enter ``Pi``).
    size : float, default 0.1
        Largest particle displacement of the first trial step, in cell sizes.

    Returns
    -------
    Tissue or None
        The moved tissue with lower ``Pi``, or None.
    """
    mode = _lowest_mode(tissue, loads)
    if mode is None:
        return None
    return escape_step(tissue, loads, mode, planar=mode.shape[1] == 3, size=size)


def escape_step(tissue: Tissue, loads: Loads | None, mode: np.ndarray, *, planar: bool,
                size: float = 0.1) -> Tissue | None:
    """A step from a saddle along an unstable ``mode``, signed and sized to lower ``Pi``.

    Parameters
    ----------
    tissue : Tissue
        The saddle (not modified).
    loads : Loads or None
        The loads (``Pi`` includes their work and the anchors).
    mode : ndarray (N, b)
        The unstable eigenvector per particle block (:attr:`Stability.mode`).
    planar : bool
        Blocks ``(x, y, theta_z)`` if True, else six per particle.
    size : float, default 0.1
        Largest particle displacement of the first trial (cell sizes); then
        ``size/3`` and ``3 size``, both signs each.

    Returns
    -------
    Tissue or None
        The moved tissue with the lowest ``Pi`` among the trials, or None if none lowers it.
    """
    pos, rot = (np.array([0, 1]), np.array([2])) if planar else (np.arange(3), np.arange(3))
    dr = np.zeros((len(mode), 3))
    dr[:, pos] = mode[:, : len(pos)]
    dth = np.zeros((len(mode), 3))
    dth[:, rot] = mode[:, len(pos):]
    return _downhill(tissue, loads, dr, dth, size)


def _downhill(tissue, loads, dr: np.ndarray, dth: np.ndarray, size: float):
    """The trial along ``(dr, dth)`` that lowers ``Pi`` most, at the first amplitude where one does."""
    unit = max(float(np.linalg.norm(dr, axis=1).max()), 1e-300)
    base = energy(tissue, loads)
    best, best_e = None, base
    for amp in (size, size / 3.0, 3.0 * size):
        for sign in (1.0, -1.0):
            a = sign * amp / unit
            trial = tissue.copy()
            trial.positions = tissue.positions + a * dr
            trial.orientations = expmap(a * dth) @ tissue.orientations
            e = energy(trial, loads)
            if e < best_e:
                best, best_e = trial, e
        if best is not None:
            return best
    return None


def _lowest_mode(tissue: Tissue, loads: Loads | None) -> np.ndarray | None:
    """The lowest mode per particle block (N, b), or None if it is not negative."""
    from .stiffness import stiffness_matrix

    K, free = stiffness_matrix(tissue, loads)
    n = K.shape[0]
    if n < 2:
        return None
    try:
        lam, vec = eigsh(K, k=1, which="SA", v0=np.full(n, 1.0 / math.sqrt(n)), tol=1e-8,
                         maxiter=max(1000, 20 * n))
    except ArpackError:
        return None
    scale = float(np.abs(K.diagonal()).mean())
    if lam[0] >= -1e-9 * scale:
        return None
    b = free.shape[1]
    blocks = np.zeros(free.size)
    blocks[free.ravel()] = vec[:, 0]
    return blocks.reshape(-1, b)
