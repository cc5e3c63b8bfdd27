"""Newton's method for mechanical equilibrium.

Equilibrium (all ``F_i = 0``, ``M_i = 0``, section "Mechanical
equilibrium") is a stationary point of

    Pi = sum_l E_l - sum_i F_ext_i . r_i - sum_i M_ext_i . theta_i
         + sum_i k0_i/2 |r_i - r0_i|^2                  (docs/design.md, eq fix1)

Unknowns are translations and infinitesimal rotations; orientations are
updated by the exponential map ``R <- exp([theta]x) R``. One iteration
(:class:`Newton`) is a few named steps:

1. measure the residual and test for a stop (:class:`~.result.StopRule`);
2. reduce the gradient to the solved unknowns (zero-mode pins, soft rigid
   rotations at a stress-free start: :mod:`.dofs`);
3. try a chord step on the kept factorisation (:mod:`.chord`);
4. otherwise a Newton step: the exact sparse Hessian, a descent direction
   down the fallback ladder (:mod:`.direction`), step limits, a line search
   on ``Pi`` (:mod:`.linesearch`); where the Hessian is indefinite, a
   trust-region step on it instead (:mod:`.trust`), which follows negative
   curvature;
5. classify a failure (line search, linear solve, floating-point floor).

The result is built by :func:`~.result.equilibrium`, the same way as RK4's.
"""

from __future__ import annotations

import numpy as np

from ..errors import EquitissueError
from ..loads import Loads
from ..mechanics.terms import link_terms
from . import dofs
from .chord import chord_step
from .direction import descent_direction, one_thread, soft_rotation_step
from .linesearch import armijo, line_search, pi_noise, residual_line_search
from .linsolve import FactorizationError
from .problem import NewtonOptions, Point, Problem, Record
from .result import Equilibrium, Reason, Stop, StopRule, equilibrium
from .trust import TrustRadius, model_decrease, steihaug, symmetric_operator
from .workspace import Workspace

__all__ = ["Newton", "Workspace", "newton"]

_EPS = np.finfo(float).eps
#: Saddle-following exact steps (LDL') are tried while the residual is at most this many times the
#: start's: the first step from a stress-free start under dead compression may raise it several-fold
#: (a stiff-bending sheet, k1 = 100 k3: 4x), and switching them off there let the descent turn the
#: sample around (the stress grid's dead compressions: 5 of 75 at 1 times the start's, none at 10).
_SADDLE_GROWTH = 10.0
_MAX_SECANT = 30  # most Broyden updates on one factorisation
_CG_REFRESH = 25  # most CG iterations of a trust-region step; more (or the cap reached) refactorises next
#: Relative model residual of the CG on a stale preconditioner (:meth:`Newton.stale_iteration`).
STALE_RTOL = 1e-2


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
    gauge: bool = True,
    follow_saddles: bool = True,
    globalization: str = "trust-region",
    corotational: bool | str = "auto",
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
    gauge : bool, default True
        Remove the zero-mode rigid motion relative to ``tissue`` (:mod:`.gauge`).
    follow_saddles : bool, default True
        Where the Hessian is indefinite, try the exact Newton step first
        (:class:`~.problem.NewtonOptions`).
    globalization : {"trust-region", "line-search"}, default "trust-region"
        Where the Hessian is indefinite: a trust-region step on it that
        follows negative curvature (:mod:`.trust`), or (the earlier method)
        the PSD-projected / damped step with a line search.
    corotational : bool or "auto", default "auto"
        A step that turns particles by more than
        :data:`~.corotation.MIN_ROTATION` moves positions along the turned
        links (:mod:`.corotation`; same tangent as the linear step, so the
        quadratic phase is unchanged); False: linear position updates;
        "auto": corotational in 3D (6N) solves, linear in planar ones (a
        triangulated sheet cannot deform in its plane without stretching,
        and there the update was measured to cost, not save, iterations).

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
    loads = Loads(tissue) if loads is None else loads
    loads.check(tissue)
    if hessian not in ("exact", "projected"):
        raise ValueError(f"hessian must be 'exact' or 'projected', not {hessian!r}")
    if not (isinstance(corotational, bool) or corotational == "auto"):
        raise ValueError(f"corotational must be True, False or 'auto', not {corotational!r}")
    if globalization not in ("trust-region", "line-search"):
        raise ValueError(f"globalization must be 'trust-region' or 'line-search', not {globalization!r}")
    options = NewtonOptions(tol=tol, linear_solver=linear_solver, max_iter=max_iter, planar=planar,
                            hessian=hessian, max_rotation=max_rotation, max_link_change=max_link_change,
                            max_time=max_time, callback=callback,
                            workspace=Workspace() if workspace is None else workspace, gauge=gauge,
                            follow_saddles=follow_saddles, globalization=globalization,
                            corotational=corotational)
    return Newton(tissue, loads, options).solve()


class Newton:
    """One Newton solve (module docstring): the iteration's state and its named steps.

    Parameters
    ----------
    tissue : Tissue
        The start (not modified).
    loads : Loads
        Checked loads and constraints.
    options : NewtonOptions
        Tolerance, limits, linear solver, workspace.

    Raises
    ------
    EquitissueError
        ``planar=True`` but the scene is not planar.
    NoEquilibriumError
        The loads admit no equilibrium (net force on a free body).
    """

    def __init__(self, tissue, loads: Loads, options: NewtonOptions) -> None:
        self.record = Record()
        self.start, self.loads, self.options = tissue, loads, options
        detected = dofs.is_planar(tissue, loads)
        if options.planar and not detected:
            raise EquitissueError("planar=True but the scene is not planar (z, t_z, n or loads out of plane)")
        self.work = tissue.copy()
        if loads.has_targets:  # displacement control: prescribed coordinates start at their targets
            self.work.positions = loads.prescribed(self.work.positions)
        self.prob = Problem(self.work, loads, detected if options.planar is None else bool(options.planar),
                            options, self.record)
        self.stop = StopRule(options.tol, options.max_iter, "max_iter", Reason.DIVERGED_MAX_ITER,
                             options.max_time, options.callback, self.record.started)
        self.history: list[float] = []
        self.res0: float | None = None
        self.chord, self.chord_ok, self.newton_res, self.secant_steps = None, True, None, []
        self.terms = None
        self.saddles = options.follow_saddles
        self.trust, self.trust_active = TrustRadius(), False
        self.stale_tried = False

    # ------------------------------------------------------------------ loop
    def solve(self) -> Equilibrium:
        """Iterate to a stop and return the result.

        Returns
        -------
        Equilibrium
            Converged or not, with its reason, residual and history.
        """
        self.terms = self.kernels(order=1)
        if self.saddles and self.balance_rotations():
            self.terms = self.kernels(order=1)
        reason, message, it = Reason.DIVERGED_MAX_ITER, "", 0
        for it in range(self.options.max_iter + 1):
            G = self.prob.gradient(self.terms.g)
            res = self.prob.residual(G)
            self.history.append(res)
            self.res0 = res if self.res0 is None else self.res0
            stop = self.stop(it, res, self.work)
            if stop is not None:
                reason, message = stop
                break
            g_true, g, soft, clamp = self.reduced_gradient(G)
            if self.chord_iteration(g, g_true, soft, clamp, res):
                continue
            failure = self.newton_iteration(g, g_true, soft, clamp, res)
            if failure is not None:
                reason, message = failure
                break
        return self.result(Stop(reason, message, it, self.history, self.options.tol))

    def kernels(self, order: int):
        """Link energies (and gradient, Hessian) at the working state (:func:`link_terms`)."""
        with self.record.phase("kernels"):
            return link_terms(self.work, planar=self.prob.planar, twist=self.prob.twist, order=order)

    def point(self) -> Point:
        """The current state as the start of a step (``Pi`` from the current link terms)."""
        return Point(self.work.positions.copy(), self.work.orientations.copy(),
                     self.prob.potential(float(self.terms.energy.sum())), self.history[-1])

    # ----------------------------------------------------------------- steps
    def balance_rotations(self) -> bool:
        """Turn each stress-free body under dead compression to moment balance; True if any turned.

        Where the loads' rotation stiffness ``S`` of a soft rotation
        (:meth:`Problem.soft_groups`) is not positive definite, the
        equilibrium next to the start is a saddle whose rigid rotation the
        linear Newton step cannot find (the Hessian has no internal stiffness
        along it yet); the body is turned rigidly to the nearest orientation
        where the loads balance in moment (:func:`~.dofs.balancing_rotation`),
        which leaves it stress free, and Newton starts from there.
        """
        prob, turned = self.prob, False
        for group, S in prob.soft_groups(prob.gradient(self.terms.g)):
            if np.linalg.eigvalsh(S).min() > 0:
                continue  # tension: the soft-rotation step finds the rotation
            m = group.members
            w = dofs.balancing_rotation(self.work.positions[m], self.loads.forces[m], self.loads.torques[m],
                                        group.axes)
            if w is not None and np.any(w != 0):
                prob.turn(m, w)
                turned = True
        self.record.stats["balancing_turns"] += turned
        return turned

    def reduced_gradient(self, G: np.ndarray):
        """The gradient on the solved unknowns: ``(g_true, g, soft, clamp)``.

        ``g`` has the pinned zero-mode unknowns zeroed and, at a stress-free
        start, the torque imbalance of soft rigid rotations projected out
        (they are clamped this iteration and stepped by
        :func:`~.direction.soft_rotation_step`).
        """
        prob = self.prob
        g_true = prob.layout.restrict(G)
        g = g_true.copy()
        soft = prob.soft_clamps(G)
        self.record.stats["soft_rotation_clamps"] += bool(soft)
        for _, rows, V, _ in soft:  # take the torque imbalance out of the pinned solve
            g[rows] -= V @ np.linalg.solve(V.T @ V, V.T @ g_true[rows])
        clamp = np.concatenate([prob.pin_index, *[c for c, *_ in soft]])
        g[clamp] = 0.0
        return g_true, g, soft, clamp

    def chord_iteration(self, g, g_true, soft, clamp, res: float) -> bool:
        """Try a chord step (:mod:`.chord`); True if one was taken.

        Parameters
        ----------
        g, g_true : ndarray (n,)
            Reduced and true gradient (:meth:`reduced_gradient`).
        soft : list
            Soft rotations this iteration (no chord step while any).
        clamp : ndarray of int
            Clamped free unknowns.
        res : float
            Current residual.

        Returns
        -------
        bool
        """
        prob = self.prob
        if self.newton_res is not None:  # the last Newton step contracted well: its factor may serve again
            self.chord_ok, self.newton_res = res <= prob.workspace.chord_contraction * self.newton_res, None
        if not (prob.reuse and self.chord_ok and not soft):
            return False
        if self.chord is None:
            self.chord = prob.workspace.memory.chord(prob.layout, clamp, self.work, prob.solver, prob.planar,
                                                     prob.twist)
        trial = None
        if self.chord is not None and len(self.secant_steps) < _MAX_SECANT:
            trial = chord_step(prob, self.chord, self.secant_steps, g, g_true, self.point())
        if trial is not None:
            self.record.stats["chord_steps"] += 1
            self.terms, taken = trial
            self.secant_steps.append(taken)
            return True
        self.record.stats["chord_rejections"] += self.chord is not None
        self.chord_ok = False
        return False

    def newton_iteration(self, g, g_true, soft, clamp, res: float) -> tuple[Reason, str] | None:
        """A Newton step with the exact Hessian; the stop reason if none was found.

        Parameters
        ----------
        g, g_true : ndarray (n,)
            Reduced and true gradient (:meth:`reduced_gradient`).
        soft : list
            Soft rotations this iteration.
        clamp : ndarray of int
            Clamped free unknowns.
        res : float
            Current residual.

        Returns
        -------
        tuple of (Reason, str) or None
            None when a step was taken.
        """
        prob = self.prob
        self.terms = self.kernels(order=2)
        rtol = float(np.clip(1e-2 * res / max(self.res0, 1e-300), 1e-12, 1e-4))
        start = self.point()
        self.chord, self.newton_res, self.secant_steps = None, res, []
        hessian = self.options.hessian
        K = None
        if hessian == "exact":
            with self.record.phase("assembly"):
                K = prob.layout.matrix(self.terms.H, prob.anchor_diag, clamp)
        if K is not None and not self.stale_tried and not soft:
            self.stale_tried = True
            if self.stale_iteration(K, g, g_true, clamp, start):
                return None
        if self.trust_active and not soft:  # the kept factorisation still preconditions: no new one
            if self.trust_iteration(K, g, None, start, res) is None:
                return None
        self.trust_active = False
        trust = self.options.globalization == "trust-region" and hessian == "exact"
        # the exact step of an indefinite system is trusted only next to the start's stationary point:
        # not once the residual has grown well beyond the start's (an LDL' costs several Cholesky factorisations)
        saddles = self.saddles and not soft and res <= _SADDLE_GROWTH * self.res0
        for rung in ([hessian] if hessian == "projected" else ["exact", "projected"]):
            try:
                step, mode = descent_direction(prob, self.terms.H, g, rtol, rung, clamp, saddles=saddles, exact=K)
            except FactorizationError as exc:
                return Reason.DIVERGED_LINEAR_SOLVE, str(exc)
            if trust and mode in ("projected", "damped") and not soft:
                return self.trust_iteration(K, g, step, start, res)
            step = soft_rotation_step(step, g_true, soft)
            blocks, full = self.limited(prob.layout.expand(step))
            if mode == "indefinite":
                alpha, trial = residual_line_search(prob, start, blocks)
                if trial is None:  # outside the saddle's basin: descend for the rest of the solve
                    self.saddles = False
            else:
                alpha, trial = line_search(prob, start, blocks, float(g_true @ prob.layout.restrict(blocks)))
            if trial is not None:
                if full and alpha == 1.0 and prob.reuse and not soft:
                    self.secant_steps = [step]  # a full Newton step starts the secant sequence
                self.terms = trial
                return None
        return self.failure(res)

    def stale_iteration(self, K, g, g_true, clamp, start) -> bool:
        """A Newton step without a factorisation, where too many links changed for a chord step; True if taken.

        Conjugate gradients on the exact Hessian, preconditioned by the kept
        factorisation as it is (:meth:`~.factor_memory.FactorMemory.stale`),
        to a relative model residual of :data:`STALE_RTOL`, then the line
        search of a Newton step. Used once per solve, at its first Newton
        iteration, when the workspace's ``stale_steps`` is on (e.g. a leap
        window of a plasticity run: tens of links changed since the last
        factorisation, the rest of the Hessian barely). Declined (the
        factorisation follows) if CG meets negative curvature or its cap, the
        preconditioner is singular, or the line search finds no decrease.

        Parameters
        ----------
        K : scipy.sparse matrix
            The exact Hessian on the free unknowns, clamped ones held.
        g, g_true : ndarray (n,)
            Reduced and true gradient (:meth:`reduced_gradient`).
        clamp : ndarray of int
            Clamped free unknowns.
        start : Point
            The state the step starts from.

        Returns
        -------
        bool
        """
        prob, record = self.prob, self.record
        if not (prob.reuse and prob.workspace.stale_steps):
            return False
        pre = prob.workspace.memory.stale(prob.layout, clamp, self.work, prob.solver)
        if pre is None:
            return False
        matvec = symmetric_operator(K, prob.layout.triangle)
        try:
            with record.phase("solve"), one_thread(len(g)):
                cg = steihaug(matvec, pre.solve, g, np.inf, rtol=STALE_RTOL, max_iter=_CG_REFRESH)
        except np.linalg.LinAlgError:  # a singular pin block of the regauged factor
            return False
        record.stats["stale_cg_iterations"] += cg.iterations
        if cg.reason != "converged":
            return False
        blocks, _ = self.limited(prob.layout.expand(cg.step))
        _, trial = line_search(prob, start, blocks, float(g_true @ prob.layout.restrict(blocks)))
        if trial is None:
            return False
        record.stats["stale_steps"] += 1
        self.terms = trial
        return True

    def trust_iteration(self, K, g, fallback, start, res: float) -> tuple[Reason, str] | None:
        """A trust-region step on the exact Hessian (:mod:`.trust`); the stop reason if none was found.

        The exact Hessian is indefinite here; the factorisation just made
        (projected or damped) preconditions Steihaug's CG on it. A rejected
        step shrinks the radius and is cut from the same CG path
        (:meth:`~.trust.SteihaugPath.within`: no new CG iterations).

        Parameters
        ----------
        K : scipy.sparse matrix
            The exact Hessian on the free unknowns, clamped ones held.
        g : ndarray (n,)
            Reduced gradient.
        fallback : ndarray (n,) or None
            The step of the factorised (positive definite) matrix, which sets
            the first radius; None: a kept factorisation preconditions.
        start : Point
            The state the step starts from.
        res : float
            Current residual.
        """
        prob, record = self.prob, self.record
        matvec = symmetric_operator(K, prob.layout.triangle)
        if self.trust.radius is None or not self.trust.radius > 0:
            self.trust.radius = float(np.sqrt(max(-(g @ fallback), 0.0)))
        cg = None
        for _ in range(30):
            if cg is not None and self.trust.radius <= cg.path.radius:  # rejected: the same CG path, cut shorter
                cg = cg.path.within(self.trust.radius)
            else:
                with record.phase("solve"), one_thread(len(g)):
                    cg = steihaug(matvec, lambda r: prob.solver.solve(r, 1e-12), g, self.trust.radius,
                                  rtol=min(0.1, np.sqrt(res)), max_iter=_CG_REFRESH)
                record.stats["trust_cg_iterations"] += cg.iterations
            blocks, _ = self.limited(prob.layout.expand(cg.step))
            s = prob.layout.restrict(blocks)
            shrink = float(np.linalg.norm(s)) / max(float(np.linalg.norm(cg.step)), 1e-300)
            predicted = model_decrease(matvec, g, s)
            with record.phase("line_search"):
                terms, pi = prob.trial(start.positions, start.orientations, blocks, 1.0, prob.torque_work(blocks))
            record.stats["line_search_trials"] += 1
            rho = (pi - start.pi) / predicted if predicted < 0 else -np.inf
            if abs(predicted) <= pi_noise(start.pi) and armijo(pi, start.pi, predicted) is None:
                rho = 1.0 if prob.residual(prob.gradient(terms.g)) < start.residual else -np.inf
            if self.trust.update(rho, shrink * cg.m_norm, cg.on_boundary and shrink == 1.0):
                record.stats["trust_steps"] += 1
                self.terms = terms
                # the kept factorisation is a modified matrix's, not a Newton matrix: no chord steps
                # on it (on plates they were all rejected, a solve and a trial each)
                self.newton_res, self.chord_ok = None, False
                # stay on the kept factorisation while CG finds negative curvature within the cap;
                # an interior CG solution suggests a positive definite Hessian (try Cholesky next),
                # and a CG run to the cap a preconditioner gone stale (refactorise)
                self.trust_active = cg.reason not in ("converged", "max_iter")
                return None
            record.stats["trust_rejections"] += 1
            prob.move(start.positions, start.orientations, blocks, 0.0)
        return self.failure(res)

    def limited(self, blocks: np.ndarray) -> tuple[np.ndarray, bool]:
        """Scale a step to the rotation and link-change limits; ``(step, unscaled)``."""
        prob, full = self.prob, True
        rot = prob.rotation(blocks)
        if rot > prob.max_rotation:
            blocks *= prob.max_rotation / rot
            full = False
        change = prob.link_change(blocks, prob.max_link_change)
        if change > prob.max_link_change:
            blocks *= prob.max_link_change / change
            self.record.stats["limited_steps"] += 1
            full = False
        return blocks, full

    def failure(self, res: float) -> tuple[Reason, str]:
        """Why no step was accepted: the floating-point floor, or the line search."""
        floor = res < 1e6 * _EPS * max(1.0, float(np.abs(self.terms.g).max(initial=0.0)))
        if floor:
            return (Reason.DIVERGED_STAGNATION,
                    f"residual {res:.3e} is at the floating-point floor; tol {self.options.tol:.1e} is not reachable")
        return Reason.DIVERGED_LINE_SEARCH, f"line search found no decrease of Pi at residual {res:.3e}"

    # ---------------------------------------------------------------- result
    def result(self, stop: Stop) -> Equilibrium:
        """The :class:`Equilibrium` of this solve (:func:`~.result.equilibrium`)."""
        prob, stats = self.prob, self.record.stats
        stats["symbolic_analyses"] = getattr(prob.solver, "analyses", 0)
        stats["pinned_zero_modes"] = int(prob.pins.sum())
        stats.update(getattr(prob.solver, "report", dict)())
        return equilibrium(self.start, self.work, self.loads, stop, dict(
            dofs=prob.layout.n_free - len(prob.pin_index), energy=prob.potential(float(self.terms.energy.sum())),
            timings=dict(self.record.timings), method="newton", linear_solver=prob.solver.name,
            planar=prob.planar, stats=stats, started=self.record.started), gauge=self.options.gauge)
