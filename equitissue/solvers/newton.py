"""Newton's method for mechanical equilibrium.

Equilibrium (all ``F_i = 0``, ``M_i = 0``, section "Mechanical
equilibrium") is a stationary point of

    Pi = sum_l E_l - sum_i F_ext_i . r_i - sum_i M_ext_i . theta_i
         + sum_i k0_i/2 |r_i - r0_i|^2                       (design.md, eq fix1)

Unknowns are translations and infinitesimal rotations; orientations are
updated by the exponential map ``R <- exp([theta]x) R``. Each iteration
assembles the exact sparse Hessian from the generated kernels, solves for
the Newton direction, and takes a backtracking line search on ``Pi``.
Where the Hessian is indefinite (compressed or buckling links) or the
factorisation fails, the direction falls back to the Hessian with every
link's local block projected onto the positive semidefinite cone, then to
Levenberg-Marquardt damping: each step is then guaranteed to descend.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..errors import EquitissueError
from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.law import optional_terms_needed
from ..mechanics.paper_form import forces as paper_forces
from ..mechanics.terms import link_terms, project_psd
from . import dofs
from .assembly import POSITION, ROTATION, DofLayout
from .chord import FactorMemory
from .linsolve import FactorizationError, choose_solver, make_solver
from .result import Equilibrium, Reason

__all__ = ["Workspace", "newton"]

_EPS = np.finfo(float).eps
_MAX_SECANT = 30  # most Broyden updates on one factorisation


@dataclass
class _Clock:
    timings: dict = field(default_factory=dict)

    @contextmanager
    def __call__(self, phase: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[phase] = self.timings.get(phase, 0.0) + time.perf_counter() - t0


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

    Attributes
    ----------
    builds, reuses : int
        How often a pattern was built / reused.
    memory : FactorMemory
        The kept factorisation (used with ``reuse_factor``).
    """

    def __init__(self, pattern_links: np.ndarray | None = None, reuse_factor: bool = True,
                 chord_contraction: float = 0.1) -> None:
        self.pattern_links = None if pattern_links is None else np.asarray(pattern_links, dtype=np.int64)
        self.reuse_factor = bool(reuse_factor)
        self.chord_contraction = float(chord_contraction)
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


class _Problem:
    """Everything fixed during one solve: scene, layout, solver, loads as blocks."""

    def __init__(self, tissue, loads: Loads, planar: bool, linear_solver: str, clock: _Clock,
                 workspace: Workspace) -> None:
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
        with clock("setup"):
            self.user_free = dofs.free_unknowns(loads, tissue.n_particles, planar)
            self.pins, self.soft = dofs.zero_mode_pins(tissue, loads, planar, self.user_free)
            self.layout, self.solver = workspace.prepare(tissue, planar, self.user_free, linear_solver)
            self.pin_index = self.layout.index[np.flatnonzero(self.pins.ravel())]
        self.reuse = workspace.reuse_factor and self.solver.direct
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
        """Gradient of Pi per particle block (N, b)."""
        G = self.layout.gradient(g_local) - self.ext
        if self.loads.has_anchors:
            dr = self.tissue.positions - self.loads.anchor_points
            G[:, : self.p] += self.k0[:, None] * dr[:, self.pos]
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
            load = dofs.rotation_stiffness(r, self.loads.forces[group.members], group.axes)
            if np.linalg.norm(internal) < 0.1 * np.linalg.norm(load):
                clamp = self.layout.index[group.dofs]
                V = dofs.rigid_modes(r, self.planar)[:, :, self.p:]  # (m, b, 3), planar (m, b, 1)
                V = V if self.planar else V @ group.axes
                rows = self.layout.index[(group.members[:, None] * self.b + np.arange(self.b)).ravel()]
                V = V.reshape(len(rows), -1)
                on = rows >= 0
                out.append((clamp[clamp >= 0], rows[on], V[on], load))
        return out

    def residual(self, G: np.ndarray) -> float:
        """Max over particles of |F_i| and |M_i| after constraints."""
        Gm = G * self.user_free
        f = np.sqrt((Gm[:, : self.p] ** 2).sum(axis=1)).max(initial=0.0)
        m = np.sqrt((Gm[:, self.p :] ** 2).sum(axis=1)).max(initial=0.0)
        return float(max(f, m))

    def potential(self, link_energy: float) -> float:
        """Pi without the torque term (path dependent; handled per step)."""
        r = self.tissue.positions
        value = link_energy - float(np.sum(self.loads.forces * r))
        if self.loads.has_anchors:
            value += self.loads.anchor_energy(r)
        return value

    def move(self, P0: np.ndarray, R0: np.ndarray, step: np.ndarray, alpha: float) -> None:
        """Set the working state to ``P0 + alpha dr``, ``exp(alpha [dtheta]x) R0``."""
        dr = np.zeros_like(P0)
        dr[:, self.pos] = alpha * step[:, : self.p]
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

    def max_link_change(self, step: np.ndarray, limit: float) -> float:
        """Largest relative change of a link vector, ``|dr_B - dr_A| / d``, a step causes.

        Exact when it exceeds ``limit``; otherwise possibly only an upper bound
        (``2 max |dr| / d_min``, with ``d_min`` a lower bound of the current
        shortest link kept by :meth:`move`), which is all the step limit needs.
        """
        if not len(self.tissue.links):
            return 0.0
        if self._floor is None:
            d = self.layout.link_differences(self.tissue.positions[:, self.pos])
            self._floor = float(np.sqrt((d**2).sum(axis=1).min()))
        bound = 2.0 * float(np.sqrt((step[:, : self.p] ** 2).sum(axis=1).max())) / max(self._floor, 1e-300)
        if self._floor > 0 and bound <= limit:
            return bound
        diff = self.layout.link_differences(np.hstack([step[:, : self.p], self.tissue.positions[:, self.pos]]))
        change2 = (diff[:, : self.p] ** 2).sum(axis=1) / (diff[:, self.p :] ** 2).sum(axis=1)
        return float(np.sqrt(change2.max()))

    def max_rotation(self, step: np.ndarray) -> float:
        """Largest rotation angle (rad) of any particle in a step."""
        return float(np.sqrt((step[:, self.p :] ** 2).sum(axis=1)).max(initial=0.0))

    def trial(self, P0: np.ndarray, R0: np.ndarray, step: np.ndarray, alpha: float, torque_work: float):
        """Move to ``P0 + alpha step`` and return the link terms (energy,
        gradient) there and ``Pi`` with the dead torques' work."""
        self.move(P0, R0, step, alpha)
        terms = link_terms(self.tissue, planar=self.planar, twist=self.twist, order=1)
        return terms, self.potential(float(terms.energy.sum())) - alpha * torque_work

    def torque_work(self, step: np.ndarray) -> float:
        """Work of the dead torques along the step direction (per unit alpha)."""
        return float(np.sum(self.ext[:, self.p :] * step[:, self.p :]))


def _direction(prob: _Problem, H: np.ndarray, g: np.ndarray, rtol: float, start: str,
               clock: _Clock, stats: dict, clamp: np.ndarray) -> tuple[np.ndarray, str]:
    """Newton direction, with the descent fallbacks of the module docstring."""
    ladder = ["exact", "projected", "damped"]
    ladder = ladder[ladder.index(start):]
    if prob.solver.name == "amg":
        V = dofs.rigid_modes(prob.tissue.positions, prob.planar)
        prob.solver.near_null_space = V.reshape(-1, V.shape[2])[prob.layout.free.ravel()]
    Hp = None
    for mode in ladder:
        if mode != "exact" and Hp is None:
            with clock("projection"):
                Hp = project_psd(H)
        with clock("assembly"):
            K = prob.layout.matrix(H if mode == "exact" else Hp, prob.anchor_diag, clamp)
        shifts = [0.0] if mode != "damped" else [s * float(np.abs(K.diagonal()).mean()) for s in
                                                 (1e-10, 1e-8, 1e-6, 1e-4, 1e-2)]
        for shift in shifts:
            try:
                with clock("factorization"):
                    prob.solver.factor(K, shift, pattern=prob.layout)
                stats["factorizations"] += 1
                if prob.reuse:
                    prob.workspace.memory.record(prob.layout, clamp, prob.tissue, K, shift)
                with clock("solve"):
                    step = prob.solver.solve(-g, rtol)
            except FactorizationError:
                stats["failed_factorizations"] += 1
                prob.workspace.memory.forget()
                continue
            if np.all(np.isfinite(step)) and float(g @ step) < 0:
                if mode != "exact":
                    stats[f"{mode}_steps"] += 1
                return step, mode
    raise FactorizationError("no descent direction: factorisation failed even with damping")


def _soft_rotation_step(step: np.ndarray, g: np.ndarray, soft) -> np.ndarray:
    """Add to a pinned step the rigid rotation the loads will stiffen.

    Where the Hessian is singular along rigid rotations ``V`` (no internal
    stress yet) the step is split as ``y + V beta``: ``y`` from the pinned
    solve with the torque imbalance projected out, and the rotation amount
    ``theta = -S^-1 V^T g`` from the load stiffness ``S``: the exact Newton
    step of ``Pi`` plus ``1/2 theta^T S theta`` (the stiffness the rotation
    has at equilibrium). Skipped when ``S`` is not positive definite
    (compressive loads: then the pinned step alone is taken).
    """
    for _, rows, V, S in soft:
        if np.linalg.eigvalsh(S).min() <= 0:
            continue
        M = np.linalg.inv(V.T @ V)
        theta = -np.linalg.solve(S, V.T @ g[rows])
        step = step.copy()
        step[rows] += V @ (theta - M @ (V.T @ step[rows]))
    return step


def _secant(z: np.ndarray, steps: list[np.ndarray]) -> np.ndarray:
    """Broyden's ("good") update of the chord direction ``z = -K_f^-1 g``.

    ``steps`` are the full steps taken since ``K_f`` (or its last Newton
    step) was factorised, each ``s_n = -B_n^-1 g_n``. With the Sherman-Morrison
    recursion of Kelley (1995, Algorithm brsol) the new step is
    ``z + sum_j s_{j+1} (s_j.z)/|s_j|^2`` scaled by ``1/(1 - s_n.z/|s_n|^2)``:
    superlinear instead of linear convergence of the chord iteration.
    """
    for j in range(len(steps) - 1):
        z = z + steps[j + 1] * (float(steps[j] @ z) / float(steps[j] @ steps[j]))
    if steps:
        z = z / (1.0 - float(steps[-1] @ z) / float(steps[-1] @ steps[-1]))
    return z


def _chord_step(prob: _Problem, chord, steps: list[np.ndarray], g: np.ndarray, g_true: np.ndarray, P0, R0,
                pi0: float, res: float, max_rotation: float, max_link_change: float, clock: _Clock,
                c1: float = 1e-4):
    """One full chord step ``-K_f^-1 g`` (:mod:`equitissue.solvers.chord`) with
    Broyden's update over the earlier ``steps`` (:func:`_secant`), kept only
    if it descends, respects the step limits, satisfies Armijo (or, where
    ``Pi``'s rounding hides the decrease, lowers the residual) and cuts the
    residual by ``chord_contraction``. Returns ``(link terms there, step)``
    or None (state restored)."""
    with clock("solve"):
        try:
            step = _secant(chord.solve(-g), steps)
        except np.linalg.LinAlgError:
            return None
    if not np.all(np.isfinite(step)) or float(g @ step) >= 0:
        return None
    blocks = prob.layout.expand(step)
    if prob.max_rotation(blocks) > max_rotation or prob.max_link_change(blocks, max_link_change) > max_link_change:
        return None
    slope = float(g_true @ prob.layout.restrict(blocks))
    with clock("line_search"):
        terms, pi = prob.trial(P0, R0, blocks, 1.0, prob.torque_work(blocks))
        res1 = prob.residual(prob.gradient(terms.g))
    noise = _pi_noise(pi0)
    decrease = pi <= pi0 + c1 * slope if abs(slope) > noise else abs(pi - pi0) <= 10 * noise
    if np.isfinite(pi) and decrease and res1 <= prob.workspace.chord_contraction * res:
        return terms, step
    prob.move(P0, R0, blocks, 0.0)
    return None


def _pi_noise(pi0: float) -> float:
    """Rounding noise of ``Pi`` near ``pi0``: decreases below it cannot be resolved."""
    return 1e3 * _EPS * max(abs(pi0), 1.0)


def _line_search(prob: _Problem, P0, R0, step_blocks, slope: float, pi0: float, res0: float,
                 clock: _Clock, stats: dict, c1: float = 1e-4, max_trials: int = 40):
    """Backtracking (Armijo) on Pi; where Pi's rounding noise hides the
    predicted decrease, accept a step that lowers the residual instead.

    Returns ``(alpha, terms)``: the accepted step length and the link terms
    (energy and gradient) there, or ``(0.0, None)`` with the state restored.
    """
    torque_work = prob.torque_work(step_blocks)
    noise = _pi_noise(pi0)
    alpha = 1.0
    with clock("line_search"):
        for _ in range(max_trials):
            terms, pi = prob.trial(P0, R0, step_blocks, alpha, torque_work)
            stats["line_search_trials"] += 1
            if np.isfinite(pi):
                if alpha * abs(slope) > noise:
                    if pi <= pi0 + c1 * alpha * slope:
                        return alpha, terms
                elif abs(pi - pi0) <= 10 * noise and prob.residual(prob.gradient(terms.g)) < res0:
                    return alpha, terms  # Pi cannot resolve this step: the residual fell
            alpha *= 0.5
    prob.move(P0, R0, step_blocks, 0.0)
    return 0.0, None


def newton(
    tissue,
    loads: Loads | None = None,
    *,
    tol: float = 1e-10,
    linear_solver: str = "auto",
    max_iter: int = 100,
    planar: bool | None = None,
    hessian: str = "exact",
    max_rotation: float = 1.0,
    max_link_change: float = 0.5,
    max_time: float | None = None,
    callback=None,
    workspace: Workspace | None = None,
) -> Equilibrium:
    """Minimise ``Pi`` by Newton's method; see :func:`equitissue.equilibrate`.

    Solves ``F_i = 0``, ``M_i = 0`` after the projections of eqs ``relaxF``,
    ``relaxM`` (anchors of eq ``fix1`` included) with the exact sparse
    Hessian, a backtracking line search on ``Pi`` and PSD-projected /
    damped fallbacks where the Hessian is indefinite.

    Parameters
    ----------
    tissue : Tissue
        Not modified; the result holds a new tissue.
    loads : Loads, optional
        External loads and constraints; default none.
    tol : float, default 1e-10
        Stop when max over particles of ``|F_i|`` (``F0 = k3 d0``) and
        ``|M_i|`` (``F0 d0``) after constraints is <= tol.
    linear_solver : {"auto", "cholmod", "amg", "superlu"}
        Linear solver for the Newton systems (see :func:`equitissue.equilibrate`).
    max_iter : int, default 100
        Most Newton iterations.
    planar : bool, optional
        None detects a planar scene and solves for ``(x, y, theta_z)``;
        False forces the 6N solve; True requires a planar scene.
    hessian : {"exact", "projected"}, default "exact"
        Use the exact Hessian first, or start with every link's block
        projected onto the positive semidefinite cone.
    max_rotation : float, default 1
        Largest particle rotation per step, in radians.
    max_link_change : float, default 0.5
        Largest relative change of any link vector per step (no link
        collapses in one step).
    max_time : float, optional
        Wall-clock limit in seconds.
    callback : callable, optional
        ``callback(iteration, residual, tissue) -> bool``; return True to stop.
    workspace : Workspace, optional
        Pattern, symbolic analysis and (with ``reuse_factor``) factorisation
        kept between calls.

    Returns
    -------
    Equilibrium
        The result (``converged``, ``reason``, ``residual``, ``history``, ...).

    Raises
    ------
    ValueError
        ``hessian`` or ``linear_solver`` is not a known name.
    EquitissueError
        ``planar=True`` but the scene is not planar.
    InvalidLoadsError
        ``loads`` do not fit ``tissue``.
    NoEquilibriumError
        The loads admit no equilibrium (net force on a free body).
    """
    t_start = time.perf_counter()
    clock = _Clock()
    loads = Loads(tissue) if loads is None else loads
    loads.check(tissue)
    if hessian not in ("exact", "projected"):
        raise ValueError(f"hessian must be 'exact' or 'projected', not {hessian!r}")
    detected = dofs.is_planar(tissue, loads)
    if planar and not detected:
        raise EquitissueError("planar=True but the scene is not planar (z, t_z, n or loads out of plane)")
    use_planar = detected if planar is None else bool(planar)
    work = tissue.copy()
    prob = _Problem(work, loads, use_planar, linear_solver, clock, Workspace() if workspace is None else workspace)
    stats = dict(factorizations=0, failed_factorizations=0, projected_steps=0, damped_steps=0,
                 line_search_trials=0, soft_rotation_clamps=0, limited_steps=0, chord_steps=0, chord_rejections=0)
    chord, chord_ok, newton_res, steps = None, True, None, []
    history: list[float] = []
    reason, message = Reason.DIVERGED_MAX_ITER, f"reached max_iter = {max_iter}"
    res0 = None
    it = 0
    with clock("kernels"):
        terms = link_terms(work, planar=use_planar, twist=prob.twist, order=1)
    for it in range(max_iter + 1):
        G = prob.gradient(terms.g)
        res = prob.residual(G)
        history.append(res)
        res0 = res if res0 is None else res0
        if not np.isfinite(res):
            reason, message = Reason.DIVERGED_NAN, "residual is NaN or infinite"
            break
        if res <= tol:
            reason, message = Reason.CONVERGED_RESIDUAL, f"residual {res:.3e} <= tol {tol:.1e}"
            break
        if it == max_iter:
            break
        if callback is not None and callback(it, res, work):
            reason, message = Reason.DIVERGED_USER, "callback requested stop"
            break
        if max_time is not None and time.perf_counter() - t_start > max_time:
            reason, message = Reason.DIVERGED_MAX_TIME, f"exceeded max_time = {max_time} s"
            break
        g_true = prob.layout.restrict(G)
        g = g_true.copy()
        soft = prob.soft_clamps(G)
        stats["soft_rotation_clamps"] += bool(soft)
        for _, rows, V, _ in soft:  # take the torque imbalance out of the pinned solve
            g[rows] -= V @ np.linalg.solve(V.T @ V, V.T @ g_true[rows])
        clamp = np.concatenate([prob.pin_index, *[c for c, *_ in soft]])
        g[clamp] = 0.0
        P0, R0 = work.positions.copy(), work.orientations.copy()
        if newton_res is not None:  # the last Newton step contracted well: its factor may serve again
            chord_ok, newton_res = res <= prob.workspace.chord_contraction * newton_res, None
        if prob.reuse and chord_ok and not soft:
            if chord is None:
                chord = prob.workspace.memory.chord(prob.layout, clamp, work, prob.solver, use_planar, prob.twist)
            trial = None if chord is None or len(steps) >= _MAX_SECANT else _chord_step(
                prob, chord, steps, g, g_true, P0, R0, prob.potential(float(terms.energy.sum())), res,
                max_rotation, max_link_change, clock)
            if trial is not None:
                stats["chord_steps"] += 1
                terms, taken = trial
                steps.append(taken)
                continue
            stats["chord_rejections"] += chord is not None
            chord_ok = False
        with clock("kernels"):
            terms = link_terms(work, planar=use_planar, twist=prob.twist, order=2)
        rtol = float(np.clip(1e-2 * res / max(res0, 1e-300), 1e-12, 1e-4))
        pi0 = prob.potential(float(terms.energy.sum()))
        chord, newton_res, steps = None, res, []
        trial = None
        for start in ([hessian] if hessian == "projected" else ["exact", "projected"]):
            try:
                step, _ = _direction(prob, terms.H, g, rtol, start, clock, stats, clamp)
            except FactorizationError as exc:
                reason, message = Reason.DIVERGED_LINEAR_SOLVE, str(exc)
                break
            step = _soft_rotation_step(step, g_true, soft)
            blocks = prob.layout.expand(step)
            full = True
            rot = prob.max_rotation(blocks)
            if rot > max_rotation:
                blocks *= max_rotation / rot
                full = False
            change = prob.max_link_change(blocks, max_link_change)
            if change > max_link_change:
                blocks *= max_link_change / change
                stats["limited_steps"] += 1
                full = False
            alpha, trial = _line_search(prob, P0, R0, blocks, float(g_true @ prob.layout.restrict(blocks)),
                                        pi0, res, clock, stats)
            if trial is not None:
                if full and alpha == 1.0 and prob.reuse and not soft:
                    steps = [step]  # a full Newton step starts the secant sequence
                break
        if trial is None:
            if reason is not Reason.DIVERGED_LINEAR_SOLVE:
                floor = res < 1e6 * _EPS * max(1.0, float(np.abs(terms.g).max(initial=0.0)))
                if floor:
                    reason = Reason.DIVERGED_STAGNATION
                    message = (f"residual {res:.3e} is at the floating-point floor; tol {tol:.1e} "
                               "is not reachable")
                else:
                    reason = Reason.DIVERGED_LINE_SEARCH
                    message = f"line search found no decrease of Pi at residual {res:.3e}"
            break
        terms = trial
    pi = prob.potential(float(terms.energy.sum()))
    return _result(tissue, work, loads, prob, reason, message, it, history, clock, stats, t_start, tol, pi)


def _result(tissue, work, loads, prob, reason, message, it, history, clock, stats, t_start, tol, pi):
    F_net, M_net = paper_forces(work, loads, constrained=False)
    F_c = F_net * loads.free_translation
    M_c = M_net * loads.free_rotation
    residual = float(max(np.linalg.norm(F_c, axis=1).max(initial=0.0),
                         np.linalg.norm(M_c, axis=1).max(initial=0.0)))
    if reason.converged and not residual <= tol:
        reason = Reason.DIVERGED_STAGNATION
        message = (f"kernel residual {history[-1]:.3e} met tol but the paper-form residual is "
                   f"{residual:.3e}")
    reactions = loads.anchor_forces(work.positions) - F_net * ~loads.free_translation
    reaction_torques = -M_net * ~loads.free_rotation
    stats["symbolic_analyses"] = getattr(prob.solver, "analyses", 0)
    stats["pinned_zero_modes"] = int(prob.pins.sum())
    if prob.solver.name == "amg":
        stats["cg_iterations"] = list(prob.solver.cg_iterations)
    result_tissue = tissue.copy()
    result_tissue.positions = work.positions.copy()
    result_tissue.orientations = work.orientations.copy()
    return Equilibrium(
        tissue=result_tissue,
        converged=reason.converged,
        reason=reason,
        message=message,
        iterations=it,
        residual=residual,
        history=np.array(history),
        dofs=prob.layout.n_free - len(prob.pin_index),
        reactions=reactions,
        reaction_torques=reaction_torques,
        energy=pi,
        wall_time=time.perf_counter() - t_start,
        timings=dict(clock.timings),
        method="newton",
        linear_solver=prob.solver.name,
        planar=prob.planar,
        stats=stats,
    )
