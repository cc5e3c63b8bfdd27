"""``equilibrate``: the one entry point to mechanical equilibrium."""

from __future__ import annotations

import functools
import inspect
import time

import numpy as np

from ..errors import ConvergenceError, require_tissue
from ..loads import Loads
from . import dofs
from .branch import branch_hint, follow_branch, met_indefinite, moves_with_s, scaled_loads
from .newton import newton
from .relax import rk4
from .result import Equilibrium, Reason, regauged
from .stepping import follow
from .stiffness import stiffness_matrix
from .threads import for_unknowns, limited
from .workspace import Workspace

__all__ = ["equilibrate", "stiffness_matrix"]


def equilibrate(
    tissue,
    loads: Loads | None = None,
    *,
    method: str = "newton",
    tol: float = 1e-10,
    linear_solver: str = "auto",
    max_iter: int | None = None,
    callback=None,
    raise_on_failure: bool = False,
    continuation: bool | str = "auto",
    validate: bool = True,
    threads: int | str | None = "auto",
    gauge: bool = True,
    stability: bool = True,
    stable: bool = False,
    **options,
) -> Equilibrium:
    """Find the mechanical equilibrium of ``tissue`` under ``loads``.

    Equilibrium means ``F_i = 0`` and ``M_i = 0`` for every particle after
    the constraints (paper section "Mechanical equilibrium", eqs ``relaxF``,
    ``relaxM``); it is a stationary point of the energy ``Pi`` of
    ``docs/design.md``.

    Parameters
    ----------
    tissue : Tissue
        Not modified; the result holds a new tissue.
    loads : Loads, optional
        External forces, torques, anchors (eq ``fix1``) and constraints, and a
        rest-length factor (``Loads.rest_scale``: the links are evaluated with
        ``rest_scale * ell``; the result's tissue keeps ``ell``, its reactions
        are those of the scaled links). Default: none (a free tissue).
    method : {"newton", "rk4"}
        ``"newton"``: Newton's method on the exact sparse Hessian (default).
        ``"rk4"``: the paper's overdamped RK4 relaxation (reference path).
    tol : float
        Stop when max over particles of ``|F_i|`` and ``|M_i|`` is <= tol
        (model force unit ``F0 = k3 d0`` when ``k3 = d0 = 1``; torques in
        ``F0 d0``).
    linear_solver : {"auto", "cholmod", "amg", "superlu"}
        Newton only. ``"auto"``: CHOLMOD if scikit-sparse is installed and the
        problem has at most ``linsolve.AUTO_DIRECT_LIMIT`` unknowns, AMG-CG
        beyond; without CHOLMOD, SuperLU up to ``linsolve.AUTO_SUPERLU_LIMIT``.
    max_iter : int, optional
        Most Newton iterations (default 100); RK4 takes ``max_steps`` instead
        and rejects ``max_iter``.
    callback : callable, optional
        ``callback(iteration, residual, tissue) -> bool``; return True to stop.
    raise_on_failure : bool
        Raise :class:`ConvergenceError` instead of returning an unconverged result.
    continuation : {"auto", True, False, "path"}
        Newton only. Load stepping: the dead forces and torques are applied in
        increments (1/8 of the load, doubled after each converged increment,
        halved after a failed one, down to 1/256), each solve warm-started
        from the last. ``"auto"`` (default): only if the direct solve fails;
        ``True``: always; ``False``: never. ``result.stats["load_steps"]``
        counts the increments. ``"path"``: follow the branch of equilibria
        connected to the start by arclength continuation
        (:func:`equitissue.continuation`, ``stable_only``) of the loads scaled
        from none to all of them (dead forces and torques times ``s``, targets
        ``s`` of the way); the result is that branch's equilibrium at the full
        load, or, where the branch loses stability first (a limit point, where
        the sample snaps through, or a bifurcation), not converged
        (:attr:`Reason.DIVERGED_UNSTABLE_PATH`), holding the branch's last
        stable state and saying at which fraction of the load it ends. Costs a
        continuation (tens to hundreds of points) and needs a direct linear
        solver; ``callback`` and ``max_time`` apply to the final Newton solve
        only, ``stable=True`` to a converged result only. ``result.stats``:
        ``path_points``, ``path_reached`` (the fraction of the load followed).
        Loads that hold the start (anchors, clamps) and nothing else: the
        direct solve.
        The other modes cannot tell a jump to another branch; a converged
        result whose solve (with load stepping: any increment) met a Hessian
        that is not positive definite says so in its message and in
        ``stats["indefinite_iterates"]``.
    validate : bool
        Check ``tissue`` (:meth:`Tissue.validate`) first. Callers that
        built and edited the tissue through its own methods (the plasticity
        layer) may skip it; the loads are always checked.
    threads : int, "auto" or None
        BLAS/OpenMP threads during the solve (:mod:`equitissue.solvers.threads`):
        ``"auto"`` (default) one thread below
        ``threads.SINGLE_THREAD_BELOW`` unknowns, where waking a second one
        costs more than it saves (measured, ``studies/BENCHMARKS.md``), the
        process's setting above; an int: that many; None: leave the setting.
    gauge : bool, default True
        Return the state in the rigid-motion gauge of ``tissue``
        (:func:`equitissue.remove_rigid_motion`): on every connected component
        free to move, the displacement from ``tissue`` has no part along the
        rigid motions that leave ``Pi`` unchanged (net translation; rotations
        about axes the loads do no work on). Solvers, planar or full unknowns
        and load stepping then agree on the state without alignment.
    stability : bool, default True
        Assess a converged result (``result.stable``, ``result.stability``:
        :func:`equitissue.check_stability`, one factorisation at the final
        state, on the unknowns solved: in-plane only for a planar solve).
    stable : bool, default False
        Return a minimum of ``Pi``. By default Newton returns the equilibrium
        next to the start, which may be a saddle (reported, not hidden); with
        ``stable=True`` it steps off a saddle along its unstable mode (both
        signs, the lower ``Pi`` kept), re-solves descending on ``Pi`` and
        repeats until the result is stable or ``max_escapes`` (option,
        default 5) steps did not get there. The descent uses PSD-projected
        steps with a line search (``globalization="line-search"``, unless
        given): like the paper's relaxation it leaves a saddle only as fast
        as the gradient pushes, where trust-region steps jump along negative
        curvature and may settle in another of several minima (measured on
        a wrinkling sheet, ``studies/RESULTS.md``).
    **options
        Newton: ``planar`` (None = detect, False = force the 6N solve),
        ``hessian`` ("exact" or "projected"), ``globalization``
        ("trust-region", the default: where the Hessian is indefinite a
        Steihaug-CG trust-region step on it, :mod:`equitissue.solvers.trust`;
        "line-search": PSD-projected / damped steps), ``corotational`` (default
        "auto": in 6N solves, steps that turn particles move positions along
        the turned links, :mod:`equitissue.solvers.corotation`), ``max_rotation`` (rad per
        step), ``max_link_change`` (largest relative change of any link
        vector per step, default 0.5, so no link collapses in one step),
        ``max_time`` (wall-clock s), ``workspace`` (a :class:`Workspace` that keeps
        the sparsity pattern and symbolic factorisation between calls, and
        with ``reuse_factor=True`` the factorisation itself for chord steps).
        RK4: ``dt``, ``max_steps``, ``max_time``, ``record_every``.

    Returns
    -------
    Equilibrium
        With ``converged``, ``reason``, ``residual``, ``history``, ``dofs``,
        ``reactions``, timings; see :class:`equitissue.Equilibrium`.

    Raises
    ------
    InvalidTissueError, InvalidLoadsError
        Malformed input (nothing is modified).
    NoEquilibriumError
        The loads admit no equilibrium (net force on a free body).
    ConvergenceError
        Only with ``raise_on_failure=True``.
    ValueError
        A bad argument, named: ``method`` not "newton" or "rk4"; ``tol`` not
        finite and > 0; ``max_iter`` < 1; ``max_time``, ``max_rotation``,
        ``max_link_change`` or RK4's ``dt`` not finite and > 0; ``continuation``
        not "auto", True or False; a Newton-only option (``max_iter``,
        ``linear_solver``) given to RK4.
    """
    require_tissue(tissue, "equilibrate")
    _check_arguments(method, tol, linear_solver, max_iter, continuation, options)
    max_iter = 100 if max_iter is None else max_iter
    if validate:
        tissue.validate()
    if loads is not None:
        loads.check(tissue)
    given, tissue = tissue, _with_rest_scale(tissue, loads)
    planar_guess = dofs.is_planar(tissue, loads) if options.get("planar") is None else options["planar"]
    unknowns = tissue.n_particles * (3 if planar_guess else 6)
    with limited(for_unknowns(unknowns, threads)):
        args = (method, tol, linear_solver, max_iter, callback, continuation)
        escapes = options.pop("max_escapes", 5)
        if method == "newton" and (stability or stable):
            options.setdefault("workspace", Workspace())
        if method == "newton" and stable:  # descend the way relaxation does (see the docstring)
            options["follow_saddles"] = False
            options.setdefault("globalization", "line-search")
        result = _solve(tissue, loads, *args, {**options, "gauge": gauge})
        if result.converged and (stability or stable):
            _assess(result, loads, options.get("workspace"))
        if stable:
            result = _to_minimum(result, tissue, loads, args, {**options, "gauge": gauge}, escapes)
        elif method == "newton" and continuation != "path":
            branch_hint(result)
    _offset_hint(result, tissue, tol)
    if tissue is not given:  # the factor belongs to the loads: the result keeps the tissue's own rest lengths
        result.tissue.rest_length = given.rest_length.copy()
    if raise_on_failure and not result.converged:
        raise ConvergenceError(f"{method} did not converge: {result.message}", result)
    return result


def _with_rest_scale(tissue, loads: Loads | None):
    """``tissue`` with the loads' rest-length factor applied (:meth:`Loads.applied_to`), solved on throughout."""
    return tissue if loads is None else loads.applied_to(tissue)


def _solve(tissue, loads, method, tol, linear_solver, max_iter, callback, continuation, options) -> Equilibrium:
    """The chosen method, with load stepping for Newton (see :func:`equilibrate`)."""
    if method == "newton":
        kwargs = dict(tol=tol, linear_solver=linear_solver, max_iter=max_iter, callback=callback, **options)
        if continuation == "path":
            return follow_branch(tissue, loads, kwargs)
        result = None
        if continuation != True:  # noqa: E712 - "auto" or False
            result = newton(tissue, loads, **kwargs)
        if continuation and (result is None or _worth_stepping(result)):
            result = _load_stepping(tissue, loads, result, kwargs)
    elif method == "rk4":
        result = rk4(tissue, loads, tol=tol, callback=callback, **options)
    else:
        raise ValueError(f"method must be 'newton' or 'rk4', not {method!r}")
    return result


def _check_arguments(method, tol, linear_solver, max_iter, continuation, options: dict) -> None:
    """Reject bad arguments with a ValueError that names them (nothing is computed)."""
    def positive(name, value, allow_none=False):
        if value is None and allow_none:
            return
        try:
            ok = bool(np.isfinite(value) and value > 0)
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"{name} must be a finite number > 0, not {value!r}")

    if method not in ("newton", "rk4"):
        raise ValueError(f"method must be 'newton' or 'rk4', not {method!r}")
    positive("tol", tol)
    if max_iter is not None and (isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer)
                                 or max_iter < 1):
        raise ValueError(f"max_iter must be an integer >= 1, not {max_iter!r}")
    named = isinstance(continuation, str) and continuation in ("auto", "path")
    if not (isinstance(continuation, bool | np.bool_) or named):
        raise ValueError(f"continuation must be 'auto', True, False or 'path', not {continuation!r}")
    if continuation == "path" and method != "newton":
        raise ValueError("continuation='path' is a Newton option (arclength continuation); RK4 relaxes in time")
    unknown = sorted(set(options) - _options_of(method))
    if unknown:
        raise TypeError(f"equilibrate: no option {', '.join(map(repr, unknown))} for method={method!r}; its "
                        f"options: {', '.join(sorted(_options_of(method)))}")
    for name in ("max_time", "max_rotation", "max_link_change", "dt"):
        if name in options:
            positive(name, options[name], allow_none=True)
    if method == "rk4":
        if linear_solver != "auto":
            raise ValueError("linear_solver is a Newton option; RK4 uses no linear solver")
        if max_iter is not None:
            raise ValueError("max_iter is a Newton option; RK4's limit is max_steps")


@functools.cache
def _options_of(method: str) -> frozenset[str]:
    """The keyword options ``equilibrate`` passes on to ``method``'s solver (and ``max_escapes``)."""
    solver = newton if method == "newton" else rk4
    own = {"tissue", "loads", "tol", "linear_solver", "max_iter", "callback", "gauge"}
    return frozenset(name for name in inspect.signature(solver).parameters if name not in own) | {"max_escapes"}


def _offset_hint(result: Equilibrium, tissue, tol: float) -> None:
    """Say so when rounding of the coordinates alone keeps the residual above ``tol``."""
    if result.converged or not tissue.n_links:
        return
    offset = float(np.abs(tissue.positions.mean(axis=0)).max())
    noise = 10 * np.finfo(float).eps * offset * float(tissue.k3.max())
    if offset > 1e3 * float(np.ptp(tissue.positions, axis=0).max()) and noise > 0.1 * tol:
        result.message += (f"; note: tolerances are absolute (F0), and at coordinates up to "
                           f"{np.abs(tissue.positions).max():.3g} cell sizes rounding alone gives forces of "
                           f"~{noise:.1e}: move the tissue near the origin or loosen tol")


def _assess(result: Equilibrium, loads, workspace) -> None:
    """Attach the stability report to a converged result (its time counted in ``timings``)."""
    from .stability import check_stability

    t0 = time.perf_counter()
    solver = result.linear_solver or "auto"
    result.stability = check_stability(result.tissue, loads, planar=result.planar,
                                       workspace=workspace if result.method == "newton" else None,
                                       linear_solver=solver)
    result.timings["stability"] = time.perf_counter() - t0


def _to_minimum(result: Equilibrium, start, loads, args, options: dict, escapes: int) -> Equilibrium:
    """From a saddle, step along the unstable mode and re-solve until stable (``stable=True``)."""
    from .stability import escape_step

    for attempt in range(escapes):
        if not result.converged or result.stable:
            break
        moved = escape_step(result.tissue, loads, result.stability.mode, planar=result.planar)
        if moved is None:
            result.message += "; no step along the unstable mode lowers Pi"
            break
        nxt = _solve(moved, loads, *args, options)
        if not nxt.converged:
            result.message += f"; re-solve after escape {attempt + 1} failed: {nxt.message}"
            break
        if options.get("gauge", True):
            regauged(nxt, start, loads)
        _assess(nxt, loads, options.get("workspace"))
        nxt.stats["escapes"] = attempt + 1
        result = nxt
    if result.converged and result.stable is False:
        result.message += f" (still a saddle after {result.stats.get('escapes', 0)} escape steps)"
    return result


def _worth_stepping(result: Equilibrium) -> bool:
    return result.reason in (Reason.DIVERGED_MAX_ITER, Reason.DIVERGED_LINE_SEARCH,
                             Reason.DIVERGED_LINEAR_SOLVE, Reason.DIVERGED_NAN)


def _load_stepping(tissue, loads: Loads | None, direct: Equilibrium | None, kwargs: dict) -> Equilibrium:
    """Apply the dead loads in adaptive increments (see ``continuation``; :func:`.stepping.follow`)."""
    if not moves_with_s(loads):
        return direct if direct is not None else newton(tissue, loads, **kwargs)
    t0 = time.perf_counter()
    indefinite = []  # per converged increment: did its iterates meet a Hessian that is not positive definite?

    def increment(state, s):
        result = newton(state, scaled_loads(loads, s, tissue.positions), **kwargs)
        if result.converged:
            indefinite.append(met_indefinite(result))
        return result

    path = follow(increment, tissue)
    last = path.result
    if not path.converged:
        # report the last state reached against the full loads, not the partial ones
        reason, message = last.reason, last.message
        last = newton(path.state, loads, **{**kwargs, "max_iter": 0})
        last.reason, last.converged = reason, False
        last.message = f"load stepping stalled at {path.reached:.4f} of the load: {message}"
    last.stats["load_steps"] = path.steps
    last.stats["indefinite_increments"] = int(sum(indefinite))
    last.stats["load_step_iterations"] = path.iterations
    direct_iterations = direct.iterations if direct is not None else 0
    last.iterations = direct_iterations + path.iterations  # everything spent, the direct attempt included
    last.wall_time = time.perf_counter() - t0 + (direct.wall_time if direct is not None else 0.0)
    if last.converged:
        last.message += f" (after load stepping in {path.steps} increments)"
    return regauged(last, tissue, loads) if kwargs.get("gauge", True) else last
