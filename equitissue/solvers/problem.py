"""One Newton solve's fixed data and working state (:class:`Problem`), its
options (:class:`NewtonOptions`), the record of what it cost
(:class:`Record`) and the point a step starts from (:class:`Point`).

The state is a particle's translation and infinitesimal rotation; a step
moves positions by ``alpha dr`` and orientations by the exponential map
``R <- exp(alpha [dtheta]x) R`` (``docs/design.md``, section 1).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.law import optional_terms_needed
from ..mechanics.terms import link_terms
from . import dofs
from .assembly import POSITION, ROTATION
from .corotation import MIN_ROTATION, Corotation, largest_rotation
from .workspace import Workspace

__all__ = ["NewtonOptions", "Point", "Problem", "Record"]

_COUNTERS = ("factorizations", "failed_factorizations", "projected_steps", "damped_steps", "line_search_trials",
             "soft_rotation_clamps", "limited_steps", "chord_steps", "chord_rejections", "indefinite_steps",
             "indefinite_factorizations", "trust_steps", "trust_rejections", "trust_cg_iterations", "balancing_turns",
             "corotational_moves", "stale_steps", "stale_cg_iterations")


@dataclass
class NewtonOptions:
    """Options of one Newton solve (see :func:`equitissue.solvers.newton.newton`).

    Attributes
    ----------
    tol : float
        Residual tolerance (``F0``; torques ``F0 d0``).
    linear_solver : str
        Registered backend name or ``"auto"`` (:mod:`.linsolve`).
    max_iter : int
        Most Newton iterations.
    planar : bool or None
        None detects a planar scene.
    hessian : {"exact", "projected"}
        Start the fallback ladder with the exact or the PSD-projected Hessian.
    max_rotation : float
        Largest particle rotation per step (rad).
    max_link_change : float
        Largest relative change of any link vector per step.
    max_time : float or None
        Wall-clock limit (s).
    callback : callable or None
        ``callback(iteration, residual, tissue) -> bool``; True stops.
    workspace : Workspace
        Kept pattern, solver and factorisation.
    gauge : bool
        Put the result in the rigid-motion gauge of the start (:mod:`.gauge`).
    follow_saddles : bool
        Where the Hessian is indefinite, first try its exact Newton step with
        a residual line search (converges to the equilibrium next to the
        start, saddle or not) before descending on ``Pi`` (which may slide
        to another equilibrium).
    globalization : {"trust-region", "line-search"}
        Where the Hessian is indefinite, a trust-region step on the exact
        Hessian that uses its negative curvature (:mod:`.trust`), or the
        PSD-projected / damped descent step with a line search.
    corotational : bool or "auto"
        Steps that turn particles move positions along the turned links
        (:mod:`.corotation`) instead of linearly; "auto": in 3D (6N) solves,
        where a sheet's bending is nearly inextensional, not in planar ones.
    """

    tol: float = 1e-10
    linear_solver: str = "auto"
    max_iter: int = 100
    planar: bool | None = None
    hessian: str = "exact"
    max_rotation: float = 1.0
    max_link_change: float = 0.5
    max_time: float | None = None
    callback: Callable | None = None
    workspace: Workspace = field(default_factory=Workspace)
    gauge: bool = True
    follow_saddles: bool = True
    globalization: str = "trust-region"
    corotational: bool | str = "auto"


@dataclass
class Record:
    """Seconds per phase and event counters of one solve.

    Attributes
    ----------
    timings : dict
        Seconds per phase (``setup``, ``kernels``, ``assembly``,
        ``factorization``, ``solve``, ``line_search``, ...).
    stats : dict
        Counters (factorisations, fallback steps, line-search trials, chord
        steps, ...).
    started : float
        ``time.perf_counter()`` at the start of the solve.
    """

    timings: dict = field(default_factory=dict)
    stats: dict = field(default_factory=lambda: dict.fromkeys(_COUNTERS, 0))
    started: float = field(default_factory=time.perf_counter)

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Add the time spent inside the block to ``timings[name]``.

        Parameters
        ----------
        name : str
            The phase.
        """
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0

    def elapsed(self) -> float:
        """Wall-clock seconds since the solve started.

        Returns
        -------
        float
            Seconds.
        """
        return time.perf_counter() - self.started


@dataclass
class Point:
    """The state a step starts from: particle arrays and ``Pi`` and residual there.

    Attributes
    ----------
    positions : ndarray (N, 3)
        Positions (cell sizes).
    orientations : ndarray (N, 3, 3)
        Rotation matrices, body to lab.
    pi : float
        ``Pi`` without the dead torques' path-dependent work (``F0 d0``).
    residual : float
        Max over particles of ``|F_i|``, ``|M_i|`` after constraints (``F0``).
    """

    positions: np.ndarray
    orientations: np.ndarray
    pi: float
    residual: float


class Problem:
    """Everything fixed during one solve: scene, layout, solver, loads as blocks,
    the step limits, and the :class:`Record` of the solve; it also moves the
    working state (``tissue``, a copy owned by the solve) along a step.

    Parameters
    ----------
    tissue : Tissue
        The working copy the solve moves (not the caller's tissue).
    loads : Loads
        Checked loads and constraints.
    planar : bool
        Planar unknowns ``(x, y, theta_z)`` or all six per particle.
    options : NewtonOptions
        Linear solver, step limits, workspace.
    record : Record
        Where timings and counters go.
    """

    def __init__(self, tissue, loads: Loads, planar: bool, options: NewtonOptions, record: Record) -> None:
        workspace = options.workspace
        clock = record.phase
        self.record = record
        self.max_rotation = options.max_rotation
        self.max_link_change = options.max_link_change
        self.tissue = tissue
        self.loads = loads
        self.planar = planar
        self.b = 3 if planar else 6
        self.pos = POSITION[self.b]
        self.rot = ROTATION[self.b]
        self.p = len(self.pos)
        self.twist = (not planar) and optional_terms_needed(tissue)
        self.workspace = workspace
        self._floor, self._floor_origin, self._floor_base = None, None, None
        self._kept_gradient, self._kept_residual = (None, None, None), (None, 0.0)
        with clock("setup"):
            self.user_free = dofs.free_unknowns(loads, tissue.n_particles, planar)
            self.pins, self.soft = dofs.zero_mode_pins(tissue, loads, planar, self.user_free)
            self.layout, self.solver = workspace.prepare(tissue, planar, self.user_free, options.linear_solver)
            self.pin_index = self.layout.index[np.flatnonzero(self.pins.ravel())]
        self.reuse = workspace.reuse_factor and self.solver.direct
        self.corotation = None
        corotate = (not planar) if options.corotational == "auto" else bool(options.corotational)
        if corotate and len(tissue.links):
            self.corotation = Corotation(tissue.links, tissue.n_particles, self.user_free[:, : self.p], planar)
        n = tissue.n_particles
        self.ext = np.zeros((n, self.b))
        self.ext[:, : self.p] = loads.forces[:, self.pos]
        self.ext[:, self.p :] = loads.torques[:, self.rot]
        self.k0 = loads.anchor_stiffness
        self.anchor_diag = None
        if loads.has_anchors:
            self.anchor_diag = np.zeros((n, self.b))
            self.anchor_diag[:, : self.p] = self.k0[:, None]

    # -------------------------------------------------------------- state
    def gradient(self, g_local: np.ndarray) -> np.ndarray:
        """Gradient of Pi per particle block (N, b), read-only.

        The last one is kept: asked again for the same link gradients at the same state (a
        step's trial, then the next iteration), it is returned without assembling it again.
        """
        if g_local is self._kept_gradient[0] and self.tissue.positions is self._kept_gradient[1]:
            return self._kept_gradient[2]
        G = self.layout.gradient(g_local) - self.ext
        if self.loads.has_anchors:
            dr = self.tissue.positions - self.loads.anchor_points
            G[:, : self.p] += self.k0[:, None] * dr[:, self.pos]
        G.flags.writeable = False
        self._kept_gradient = (g_local, self.tissue.positions, G)
        return G

    def soft_clamps(self, G: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Soft rotations to treat specially in this iteration: those whose
        internal-stress stiffness is still far below the loads' (at the
        stress-free start the Hessian is singular along them; see
        :class:`equitissue.dofs.SoftRotation`).

        Returns a list of ``(clamp, rows, V, S)``: free-unknown indices to pin,
        the free unknowns of the component, its rigid rotation modes there
        (rows x k) and the load stiffness S (k x k) of those rotations.
        """
        out = []
        for group, load in self.soft_groups(G):
            r = self.tissue.positions[group.members]
            clamp = self.layout.index[group.dofs]
            V = dofs.rigid_modes(r, self.planar)[:, :, self.p:]  # (m, b, 3), planar (m, b, 1)
            V = V if self.planar else V @ group.axes
            rows = self.layout.index[(group.members[:, None] * self.b + np.arange(self.b)).ravel()]
            V = V.reshape(len(rows), -1)
            on = rows >= 0
            out.append((clamp[clamp >= 0], rows[on], V[on], load))
        return out

    def soft_groups(self, G: np.ndarray) -> list:
        """The soft rotations (:class:`~.dofs.SoftRotation`) whose internal
        stresses are still far from carrying the loads, each with the loads'
        rotation stiffness ``S`` (k, k): ``[(group, S), ...]``."""
        if not self.soft:
            return []
        g3 = np.zeros((len(G), 3))  # internal part of the gradient G of Pi
        g3[:, self.pos] = G[:, : self.p] + self.ext[:, : self.p]
        if self.loads.has_anchors:
            g3 -= self.k0[:, None] * (self.tissue.positions - self.loads.anchor_points)
        out = []
        for group in self.soft:
            f_ext = self.loads.forces[group.members]
            if np.linalg.norm(g3[group.members]) > 0.1 * np.linalg.norm(f_ext):
                continue  # internal stresses are already carrying the loads
            r = self.tissue.positions[group.members]
            internal = dofs.rotation_stiffness(r, g3[group.members], group.axes)
            load = dofs.rotation_stiffness(r, f_ext, group.axes)
            if np.linalg.norm(internal) < 0.1 * np.linalg.norm(load):
                out.append((group, load))
        return out

    def turn(self, members: np.ndarray, rotation: np.ndarray) -> None:
        """Turn particles rigidly about their centroid (positions and orientations).

        Parameters
        ----------
        members : ndarray of int
            The particles (a connected component).
        rotation : ndarray (3,)
            Rotation vector (rad, lab frame).
        """
        Q = expmap(rotation)
        r = self.tissue.positions[members]
        c = r.mean(axis=0)
        positions = self.tissue.positions.copy()
        positions[members] = c + (r - c) @ Q.T
        orientations = self.tissue.orientations.copy()
        orientations[members] = Q @ orientations[members]
        self.tissue.positions, self.tissue.orientations = positions, orientations
        self._floor = None

    def residual(self, G: np.ndarray) -> float:
        """Max over particles of |F_i| and |M_i| after constraints (kept for the last ``G``)."""
        if G is self._kept_residual[0]:
            return self._kept_residual[1]
        Gm = G * self.user_free
        f = np.sqrt((Gm[:, : self.p] ** 2).sum(axis=1)).max(initial=0.0)
        m = np.sqrt((Gm[:, self.p :] ** 2).sum(axis=1)).max(initial=0.0)
        value = float(max(f, m))
        if not G.flags.writeable:  # a gradient of :meth:`gradient`: it cannot change under the kept value
            self._kept_residual = (G, value)
        return value

    def potential(self, link_energy: float) -> float:
        """Pi without the torque term (path dependent; handled per step)."""
        r = self.tissue.positions
        value = link_energy - float(np.sum(self.loads.forces * r))
        if self.loads.has_anchors:
            value += self.loads.anchor_energy(r)
        return value

    def move(self, P0: np.ndarray, R0: np.ndarray, step: np.ndarray, alpha: float) -> None:
        """Set the working state to ``P0 + alpha dr``, ``exp(alpha [dtheta]x) R0``.

        Parameters
        ----------
        P0, R0 : ndarray
            Positions (N, 3) and orientations (N, 3, 3) the step starts from.
        step : ndarray (N, b)
            Translations and rotations per particle block.
        alpha : float
            Step length (0 restores the start).
        """
        dr = np.zeros_like(P0)
        dr[:, self.pos] = alpha * step[:, : self.p]
        if self._corotates(step, alpha):
            w = self.corotation.link_rotations(step, alpha)
            dr[:, self.pos] += self.corotation.correction(P0[:, self.pos], dr[:, self.pos], w)
            self.record.stats["corotational_moves"] += 1
        if self._floor is not None:  # shortest-link lower bound, relative to the state at P0
            if P0 is not self._floor_origin:
                self._floor_origin, self._floor_base = P0, self._floor
            self._floor = self._floor_base - 2.0 * float(np.sqrt((dr**2).sum(axis=1).max(initial=0.0)))
            if self._floor <= 0:
                self._floor = None
        self.tissue.positions = P0 + dr
        if self.planar:  # exp([phi e_z]x) R0: rotate the first two rows
            phi = alpha * step[:, 2]
            c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
            R = R0.copy()
            R[:, 0], R[:, 1] = c * R0[:, 0] - s * R0[:, 1], s * R0[:, 0] + c * R0[:, 1]
            self.tissue.orientations = R
            return
        dth = np.zeros_like(P0)
        dth[:, self.rot] = alpha * step[:, self.p :]
        self.tissue.orientations = expmap(dth) @ R0

    def _corotates(self, step: np.ndarray, alpha: float) -> bool:
        """Whether ``alpha * step`` moves positions corotationally (:mod:`.corotation`)."""
        return self.corotation is not None and alpha != 0.0 and abs(alpha) * self.rotation(step) > MIN_ROTATION

    def link_change(self, step: np.ndarray, limit: float) -> float:
        """Largest relative change of a link vector, ``|dr_B - dr_A| / d``, a step causes.

        For a corotational step (:mod:`.corotation`) the change is the step's
        deformation of the link, ``|de - w x e| / d``: turning is not limited here
        (``max_rotation`` does that).

        Exact when it exceeds ``limit``; otherwise possibly only an upper bound
        (``2 max |dr| / d_min``, with ``d_min`` a lower bound of the current
        shortest link kept by :meth:`move`), which is all the step limit needs.

        Parameters
        ----------
        step : ndarray (N, b)
            The step per particle block.
        limit : float
            The limit the caller tests against.

        Returns
        -------
        float
            The change (or an upper bound of it below ``limit``).
        """
        if not len(self.tissue.links):
            return 0.0
        if self._corotates(step, 1.0):  # the deformation the step makes, its turn taken out
            x = self.tissue.positions[:, self.pos]
            w = self.corotation.link_rotations(step, 1.0)
            change = self.corotation.deformation(x, step[:, : self.p], w)
            length2 = (self.corotation.vectors(x) ** 2).sum(axis=1)
            return float(np.sqrt(((change**2).sum(axis=1) / length2).max()))
        if self._floor is None:
            d = self.layout.link_differences(self.tissue.positions[:, self.pos])
            self._floor = float(np.sqrt((d**2).sum(axis=1).min()))
        bound = 2.0 * float(np.sqrt((step[:, : self.p] ** 2).sum(axis=1).max())) / max(self._floor, 1e-300)
        if self._floor > 0 and bound <= limit:
            return bound
        diff = self.layout.link_differences(np.hstack([step[:, : self.p], self.tissue.positions[:, self.pos]]))
        change2 = (diff[:, : self.p] ** 2).sum(axis=1) / (diff[:, self.p :] ** 2).sum(axis=1)
        return float(np.sqrt(change2.max()))

    def rotation(self, step: np.ndarray) -> float:
        """Largest rotation angle (rad) of any particle in a step."""
        return largest_rotation(step, self.p)

    def trial(self, P0: np.ndarray, R0: np.ndarray, step: np.ndarray, alpha: float, torque_work: float):
        """Move to ``P0 + alpha step`` and return the link terms (energy,
        gradient) there and ``Pi`` with the dead torques' work.

        Parameters
        ----------
        P0, R0 : ndarray
            The start of the step.
        step : ndarray (N, b)
            The step per particle block.
        alpha : float
            Step length.
        torque_work : float
            Work of the dead torques per unit ``alpha`` (:meth:`torque_work`).

        Returns
        -------
        terms : LinkTerms
            Energy and gradient of every link there.
        pi : float
            ``Pi`` there (``F0 d0``).
        """
        self.move(P0, R0, step, alpha)
        terms = link_terms(self.tissue, planar=self.planar, twist=self.twist, order=1)
        return terms, self.potential(float(terms.energy.sum())) - alpha * torque_work

    def torque_work(self, step: np.ndarray) -> float:
        """Work of the dead torques along the step direction (per unit alpha)."""
        return float(np.sum(self.ext[:, self.p :] * step[:, self.p :]))


