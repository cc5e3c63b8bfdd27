"""Pseudo-arclength continuation of equilibria: ``grad Pi(x; s) = 0`` along a load parameter ``s``.

An equilibrium path is the curve of states ``x`` (translations and
infinitesimal rotations per particle, ``docs/design.md`` section 1) and
parameter values ``s`` (a force factor, a prescribed strain, ...) with
``G(x, s) = grad Pi(x; s) = 0``, ``Pi`` of ``docs/design.md`` under the loads
``loads_at(s)``. Newton (:func:`equitissue.equilibrate`) finds one point;
this module follows the curve through limit points (``s`` turns back:
snap-through) and bifurcations (another branch crosses: buckling), keeping
track of stability on the way (Keller's pseudo-arclength method):

* **Predictor.** From a converged point, a step ``sigma`` along the unit
  tangent ``t = (z, 1) / |(z, 1)|`` with ``K z = -dG/ds``, oriented to
  continue the previous tangent; in 3D (6N) its positions follow the turned
  links (:mod:`.corotation`, as Newton's steps: the same tangent, bent onto
  arcs where particles turn by more than ``MIN_ROTATION``). The metric is ``|(dx, ds)|^2 = w |dx|^2 +
  ds^2``; ``w`` makes the start's tangent 45 degrees (``w = 1 / |z_0|^2``),
  but is at least ``1 / (n D^2)`` (``n`` unknowns, ``D`` the tissue's
  largest extent), so that a start whose linear response moves the tissue
  by more than its own size (a soft plate from flat, stiffened by its
  membrane as it deflects) does not make every later move look small.
* **Corrector.** Newton on the bordered system ``[[K, G_s], [c_x^T, c_s]]
  (dx, ds) = -(G, N)`` with the arclength row ``N = c . (x - x_i, s - s_i) -
  sigma`` (``c = (w t_x, t_s)``), solved by block elimination: one sparse
  factorisation of ``K`` per iteration (the library's linear-solver layer,
  :mod:`.linsolve`: CHOLMOD's Cholesky where ``K`` is positive definite,
  its LDL' where not), two solves, ``K a = G`` and ``K b = G_s``, then
  ``ds = (c_x . a - N) / (c_s - c_x . b)``, ``dx = -a - b ds``. The first
  iterations are chord steps on the previous point's factorisation (and its
  ``b``: one solve each) while they halve the residual; then Newton. ``G_s =
  dG/ds`` is the load change (dead loads, anchors) and, where ``s`` moves
  prescribed coordinates (displacement control), a forward finite difference
  of the gradient in ``s``. Rigid zero modes are pinned as the Newton solver
  pins them (:func:`.dofs.zero_mode_pins`); a clamped or displacement-
  controlled scene has none. Orientations move by the exponential map.
* **Step size** adapts to the corrector's iterations; a point whose corrector
  did not reach ``tol`` is never recorded (the step is halved and retried).
  The opening step is the one of ``step``, or shorter where its predictor
  would move a particle by more than ``MAX_PREDICTOR_MOVE`` cell sizes; the
  steps then range from 1/1000 of the opening step to 4 times ``step``'s.
* **Stability** at every point: the inertia of the factorisation of ``K``
  there (Sylvester's law: the negative pivots of LDL' are its negative
  eigenvalues; a successful Cholesky proves none). To save factorisations,
  a point whose corrector converged in at most ``REUSE_ITERATIONS`` chord
  steps keeps the previous factorisation for its tangent (up to
  ``inertia_every - 1`` points in a row); its inertia is taken from the next
  counted point when that equals the last counted one's, else the skipped
  points are factorised in order to find where it changed. A change of the
  count between two points is a critical point (``det K`` changes sign); it is
  located by bisection in arclength on the inertia (accelerated by a
  safeguarded secant on the eigenvalue nearest zero) and classified as a
  limit point when ``t_s`` changes sign there, a bifurcation otherwise.
* **Branch switching** (:func:`branch_paths`): from a bifurcation, along the
  null mode of ``K`` (inverse iteration), made orthogonal to the path's
  tangent, on the hyperplane at one step's distance, both directions.
* States are recorded in the start's rigid-motion gauge (:mod:`.gauge`).

The result is a :class:`~.path.Path`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConvergenceError, require_tissue
from ..io.progress import progress as progress_bar
from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.law import optional_terms_needed
from ..mechanics.terms import link_terms
from . import dofs
from .assembly import POSITION, ROTATION
from .corotation import MIN_ROTATION, Corotation, largest_rotation
from .gauge import remove_rigid_motion
from .linsolve import FactorizationError
from .threads import for_unknowns, limited
from .workspace import Workspace

__all__ = ["continuation"]

#: Largest system whose inertia is counted by dense eigenvalues when the backend cannot count it.
DENSE_INERTIA_LIMIT = 3000
#: A chord step (previous point's factorisation) is kept up while it cuts the residual at least this much.
CHORD_CONTRACTION = 0.5
#: Default of ``continuation(..., inertia_every=)``: factorise at least every this many points.
INERTIA_EVERY = 3
#: A point keeps the previous factorisation only if its corrector converged in at most this many chord steps.
REUSE_ITERATIONS = 2
#: A corrected point is rejected (the step halved) when some particle moved farther from its
#: predicted position than this fraction of the predictor's largest move: the corrector left the
#: branch, e.g. across a fold whose snap is local (a few cells), which the path metric, a norm
#: over the whole tissue, and the tangent barely see (measured: a 300-cell shear, jump 0.93, steps on
#: the branch 0.02-0.07; a jump at 0.46 once the predictor moved 2 cell sizes).
MAX_CORRECTION = 0.25
#: A predictor step moving some particle farther than this many mean rest lengths is not tried
#: (the step is halved): on a branch whose folds are local, steps must resolve a cell's snap.
MAX_PREDICTOR_MOVE = 0.5


@dataclass
class Options:
    """Numerical options of one continuation (see :func:`continuation`)."""

    tol: float
    max_corrector: int
    min_step: float
    max_step: float
    locate_tol: float
    max_points: int
    stable_only: bool
    inertia_every: int = 1


@dataclass
class PointData:
    """A converged point of the path: state, parameter, tangent and stability there.

    Attributes
    ----------
    positions : ndarray (N, 3)
        Positions (cell sizes), prescribed coordinates at their targets for ``s``.
    orientations : ndarray (N, 3, 3)
        Rotation matrices, body to lab.
    s : float
        The parameter.
    tangent : ndarray (n + 1,)
        Unit tangent ``(t_x, t_s)`` in the path metric, oriented along the path.
    negative_modes : int or None
        Negative eigenvalues of ``K`` (None: the backend could not count them).
    residual : float
        Max over particles of ``|F_i|``, ``|M_i|`` (``F0``).
    iterations : int
        Corrector iterations it took.
    factorizations : int
        Factorisations it took (corrector and the one at the point).
    seconds : float
        Wall time it took (failed attempts and, for a located point, the bisection included).
    chord : tuple or None
        ``(solve, b, token)``: the kept factorisation (at this point, or at an earlier one when
        the inertia was not counted here), ``b = K^-1 G_s`` with it, valid while
        ``System.factorizations == token`` (the next corrector's chord steps).
    counted : bool
        True if ``K`` was factorised at this point (its inertia counted); False: the inertia of
        the last counted point, confirmed or corrected when the next one is counted.
    step_length : float
        The arclength of the step that reached this point from the previous one.
    gradient : ndarray (N, b) or None
        The gradient blocks at the point (the corrector's last evaluation).
    """

    positions: np.ndarray
    orientations: np.ndarray
    s: float
    tangent: np.ndarray
    negative_modes: int | None
    residual: float
    iterations: int = 0
    factorizations: int = 0
    seconds: float = 0.0
    chord: tuple | None = None
    counted: bool = True
    step_length: float = 0.0
    gradient: np.ndarray | None = None


class System:
    """The equilibrium equations ``G(x, s) = 0`` of one scene, on a fixed set of unknowns.

    Parameters
    ----------
    tissue : Tissue
        The scene's tissue (topology, stiffnesses; its state is not used).
    loads_at : callable
        ``loads_at(s) -> Loads``; every value must constrain the same unknowns.
    planar : bool
        Planar unknowns ``(x, y, theta_z)`` or six per particle.
    linear_solver : str
        A direct backend of :mod:`.linsolve` (or ``"auto"``).
    workspace : Workspace
        Kept layout, solver and symbolic analysis.
    reference : Loads
        Loads that decide the zero-mode pins (the loaded end of the path).
    span : float
        ``|stop - start|``: sets the finite-difference step in ``s``.
    """

    def __init__(self, tissue, loads_at: Callable[[float], Loads], planar: bool, linear_solver: str,
                 workspace: Workspace, reference: Loads, span: float) -> None:
        self.tissue, self.loads_at, self.planar = tissue.copy(), loads_at, planar
        self.rest_length = tissue.rest_length.copy()  # ell; times Loads.rest_scale per parameter value
        self.cell_size = float(self.rest_length.mean()) if len(self.rest_length) else 1.0
        self.b = 3 if planar else 6
        self.pos, self.rot = POSITION[self.b], ROTATION[self.b]
        self.p = len(self.pos)
        self.twist = (not planar) and optional_terms_needed(tissue)
        self.free = dofs.free_unknowns(reference, tissue.n_particles, planar)
        pins, self.soft = dofs.zero_mode_pins(tissue, reference, planar, self.free)
        self.layout, self.solver = workspace.prepare(tissue, planar, self.free, linear_solver)
        if not getattr(self.solver, "direct", False):
            raise ValueError(f"continuation needs a direct linear solver (cholmod or superlu), not "
                             f"{self.solver.name!r}: the inertia along the path comes from its factorisation")
        self.clamp = self.layout.index[np.flatnonzero(pins.ravel())]
        # as Newton's "auto": positions along turned links in 3D (the predictor bent onto arcs)
        self.corotation = (Corotation(tissue.links, tissue.n_particles, self.free[:, : self.p], planar)
                           if not planar and len(tissue.links) else None)
        self.n = self.layout.n_free
        self.h = 1e-6 * span
        self.factorizations = 0
        self._cache: dict[float, Loads] = {}
        # only CHOLMOD's Cholesky fails on an indefinite matrix; SuperLU's LU succeeds and proves nothing
        self._cholesky = getattr(self.solver, "name", "") == "cholmod"
        self._definite = self._cholesky

    # ----------------------------------------------------------------- loads
    def loads(self, s: float) -> Loads:
        """``loads_at(s)``, checked once per value (the last few kept)."""
        s = float(s)
        if s not in self._cache:
            loads = self.loads_at(s)
            if not isinstance(loads, Loads):
                raise TypeError(f"loads_at({s!r}) returned {type(loads).__name__}, not Loads")
            loads.check(self.tissue)
            if not np.array_equal(dofs.free_unknowns(loads, self.tissue.n_particles, self.planar), self.free):
                raise ValueError(f"loads_at({s!r}) constrains other unknowns than loads_at at the path's end: "
                                 "the parameter may change loads and targets, not which coordinates are held")
            if len(self._cache) > 8:
                self._cache.pop(next(iter(self._cache)))
            self._cache[s] = loads
        return self._cache[s]

    def place(self, positions: np.ndarray, s: float) -> np.ndarray:
        """``positions`` with the coordinates prescribed by ``loads_at(s)`` at their targets."""
        loads = self.loads(s)
        return loads.prescribed(positions) if loads.has_targets else positions

    # -------------------------------------------------------------- gradient
    def _load_part(self, positions: np.ndarray, loads: Loads) -> np.ndarray:
        """The loads' part of the gradient of ``Pi`` (N, b): ``-F_ext``, ``-M_ext``, anchors (eq ``fix1``)."""
        G = np.zeros((len(positions), self.b))
        G[:, : self.p] = -loads.forces[:, self.pos]
        G[:, self.p :] = -loads.torques[:, self.rot]
        if loads.has_anchors:
            G[:, : self.p] += loads.anchor_stiffness[:, None] * (positions - loads.anchor_points)[:, self.pos]
        return G

    def terms(self, positions: np.ndarray, orientations: np.ndarray, order: int, s: float):
        """Link terms (:func:`link_terms`) at a state, the rest lengths those of ``loads_at(s)``
        (``ell`` times its ``rest_scale``, :meth:`Loads.applied_to`)."""
        scale = self.loads(s).rest_scale
        self.tissue.rest_length = self.rest_length if scale is None else self.rest_length * scale
        self.tissue.positions, self.tissue.orientations = positions, orientations
        return link_terms(self.tissue, planar=self.planar, twist=self.twist, order=order)

    def gradient_blocks(self, positions, orientations, s: float) -> np.ndarray:
        """``grad Pi`` per particle block (N, b) at a state and parameter."""
        terms = self.terms(positions, orientations, 1, s)
        return self.layout.gradient(terms.g) + self._load_part(positions, self.loads(s))

    def residual(self, G: np.ndarray) -> float:
        """Max over particles of ``|F_i|`` and ``|M_i|`` on the free unknowns (pins included)."""
        Gm = G * self.free
        f = np.sqrt((Gm[:, : self.p] ** 2).sum(axis=1)).max(initial=0.0)
        m = np.sqrt((Gm[:, self.p :] ** 2).sum(axis=1)).max(initial=0.0)
        return float(max(f, m))

    def reduced(self, G: np.ndarray) -> np.ndarray:
        """The free part of ``G`` as a vector, pinned zero-mode unknowns zeroed."""
        g = self.layout.restrict(G)
        g[self.clamp] = 0.0
        return g

    def g_s(self, positions, orientations, s: float, G: np.ndarray) -> np.ndarray:
        """``dG/ds`` on the free unknowns (pins zeroed), ``G`` the gradient blocks at ``(x, s)``:
        the load change, and where ``s`` moves prescribed coordinates or rest lengths
        (``Loads.rest_scale``) a forward finite difference of the gradient (step ``1e-6 |stop -
        start|``; relative error ~1e-6, which only the corrector's Jacobian and the predictor
        see, never the converged points)."""
        here, ahead = self.loads(s), self.loads(s + self.h)
        moves = here.has_targets and not np.array_equal(here.targets, ahead.targets, equal_nan=True)
        if moves or not _same_scale(here.rest_scale, ahead.rest_scale):
            Ghi = self.gradient_blocks(self.place(positions, s + self.h), orientations, s + self.h)
            return self.reduced((Ghi - G) / self.h)
        return self.reduced((self._load_part(positions, ahead) - self._load_part(positions, here)) / self.h)

    # ---------------------------------------------------------------- matrix
    def factorise(self, positions, orientations, s: float):
        """Factorise ``K`` at a state; ``(solve, negative_modes, G)`` with ``G`` the gradient blocks there.

        CHOLMOD: Cholesky first (success proves ``K`` positive definite), its
        LDL' otherwise (the next call starts with LDL' while ``K`` stays
        indefinite). Other direct backends: their indefinite factorisation,
        the inertia by dense eigenvalues up to ``DENSE_INERTIA_LIMIT`` unknowns
        (None beyond: critical points are then not detected).

        Raises
        ------
        FactorizationError
            ``K`` is singular (a zero pivot).
        """
        terms = self.terms(positions, orientations, 2, s)
        diag = None
        loads = self.loads(s)
        if loads.has_anchors:
            diag = np.zeros(self.free.shape)
            diag[:, : self.p] = loads.anchor_stiffness[:, None]
        K = self.layout.matrix(terms.H, diag, self.clamp)
        self.last_K = K
        G = self.layout.gradient(terms.g) + self._load_part(positions, loads)
        if self._definite:
            self.factorizations += 1
            try:
                self.solver.factor(K, 0.0, pattern=self.layout)
                return self.solver.solve, 0, G
            except FactorizationError:
                pass
        self.factorizations += 1
        solve, negative = self.solver.factor_indefinite(K, pattern=self.layout)
        if negative is None and self.n <= DENSE_INERTIA_LIMIT:
            negative = _dense_negative(K, self.layout.triangle)
        self._definite = self._cholesky and negative == 0
        return solve, negative, G

    def nearest_eigenvalue(self, solve, v: np.ndarray | None, sweeps: int = 4) -> tuple[float, np.ndarray]:
        """Estimate of the eigenvalue of the last factorised ``K`` nearest zero, and its vector.

        Inverse iteration (``sweeps`` solves with that factorisation) from ``v`` (warm start;
        None: a fixed random vector), then the Rayleigh quotient. Continuous along the path, it
        changes sign where the inertia changes; :meth:`Tracer.locate` interpolates it.

        Parameters
        ----------
        solve : callable
            The factorisation of the last ``K`` (:meth:`factorise`).
        v : ndarray (n,) or None
            Start vector.
        sweeps : int
            Inverse-iteration sweeps.

        Returns
        -------
        mu : float
            Rayleigh quotient (units of ``K``).
        v : ndarray (n,)
            Unit vector.
        """
        v = np.random.default_rng(0).standard_normal(self.n) if v is None else v.copy()
        for _ in range(sweeps):
            v[self.clamp] = 0.0
            v = np.asarray(solve(v)).ravel()
            v /= np.linalg.norm(v)
        K = self.last_K
        Kv = K @ v
        if self.layout.triangle == "lower":
            Kv = Kv + K.T @ v - K.diagonal() * v
        return float(v @ Kv), v

    # ----------------------------------------------------------------- state
    def gauged(self, reference, positions, orientations, s: float) -> tuple[np.ndarray, np.ndarray]:
        """A state in the rigid-motion gauge of ``reference`` (:func:`~.gauge.remove_rigid_motion`), as
        :func:`equitissue.equilibrate` returns it; unchanged when nothing was pinned (no zero modes)."""
        if not len(self.clamp):
            return positions, orientations
        state = remove_rigid_motion(reference, reference.with_state(positions, orientations), self.loads(s),
                                    planar=self.planar)
        return state.positions, state.orientations

    def move(self, positions, orientations, dx: np.ndarray, s: float,
             turn: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The state moved by the free-unknown increment ``dx`` (translations added, rotations by
        the exponential map ``R <- exp([dtheta]x) R``), prescribed coordinates placed for ``s``.
        ``turn`` (the predictor): in 3D, positions along the turned links (:mod:`.corotation`)."""
        blocks = self.layout.expand(dx)
        P = positions.copy()
        dr = blocks[:, : self.p]
        if turn and self.corotation is not None and largest_rotation(blocks, self.p) > MIN_ROTATION:
            w = self.corotation.link_rotations(blocks, 1.0)
            dr = dr + self.corotation.correction(positions[:, self.pos], dr, w)
        P[:, self.pos] += dr
        theta = np.zeros_like(positions)
        theta[:, self.rot] = blocks[:, self.p :]
        return self.place(P, s), expmap(theta) @ orientations


def _same_inertia(a: PointData, b: PointData) -> bool:
    """Equal negative-mode counts (an unknown count, None, is never a change)."""
    return a.negative_modes is None or b.negative_modes is None or a.negative_modes == b.negative_modes


def _same_scale(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Equal rest-length factors (None is a factor of 1)."""
    if a is None and b is None:
        return True
    n = len(a) if a is not None else len(b)
    return np.array_equal(np.ones(n) if a is None else a, np.ones(n) if b is None else b)


def _dense_negative(K, triangle: str) -> int:
    """Negative eigenvalues of a small matrix (dense), for backends without inertia."""
    A = K.toarray()
    if triangle == "lower":
        A = A + A.T - np.diag(np.diag(A))
    w = np.linalg.eigvalsh(A)
    return int((w < -1e-10 * max(np.abs(w).max(), 1.0)).sum())


@dataclass
class Border:
    """The extra row of the bordered system: ``c_x . dx_total + c_s ds_total = sigma``."""

    c_x: np.ndarray
    c_s: float
    sigma: float


class Corrector:
    """Newton on the bordered system from a predicted state (module docstring).

    Parameters
    ----------
    system : System
        The equations.
    options : Options
        Tolerance and iteration limit.
    weight : float
        The path metric's weight ``w`` (a step longer than twice the predictor's is divergence).
    """

    def __init__(self, system: System, options: Options, weight: float = 1.0) -> None:
        self.system, self.options, self.weight = system, options, weight

    def solve(self, base: PointData, dx0: np.ndarray, ds0: float, border: Border) -> PointData | None:
        """Correct the prediction ``base + (dx0, ds0)`` onto ``G = 0`` and the border row.

        Returns
        -------
        PointData or None
            The converged point (its tangent not yet set), or None if the
            corrector failed (diverged, singular, or not within ``max_corrector`` iterations).
        """
        sys = self.system
        acc_x, acc_s = dx0.copy(), float(ds0)
        s = base.s + acc_s
        P, R = sys.move(base.positions, base.orientations, dx0, s, turn=True)
        predicted, reach_x = P, _largest_move(P, base.positions)
        if reach_x > MAX_PREDICTOR_MOVE * sys.cell_size:
            return None
        last, spent, chords = np.inf, sys.factorizations, 0
        reach = max(float(np.sqrt(self.weight * dx0 @ dx0 + ds0 * ds0)), abs(border.sigma))
        chord = base.chord if base.chord is not None and base.chord[2] == sys.factorizations else None
        for it in range(self.options.max_corrector + 1):
            G = sys.gradient_blocks(P, R, s)
            res = sys.residual(G)
            N = float(border.c_x @ acc_x + border.c_s * acc_s - border.sigma)
            if not np.isfinite(res) or (it > 1 and res > 1e3 * last):
                return None
            if res <= self.options.tol and abs(N) <= 1e-9 * max(abs(border.sigma), 1e-300):
                if it and _largest_move(P, predicted) > MAX_CORRECTION * reach_x:
                    return None  # another branch
                return PointData(P, R, s, np.zeros(0), None, res, it, sys.factorizations - spent, gradient=G)
            if it == self.options.max_corrector:
                return None
            if chord is not None and (chords == 0 or res <= CHORD_CONTRACTION * last):
                dx, ds = _chord_step(chord, sys.reduced(G), border, N)
                chords += 1
            else:
                chord = None
                try:
                    solve, _, G = sys.factorise(P, R, s)
                except FactorizationError:
                    return None
                dx, ds = _bordered_step(solve, sys.reduced(G), sys.g_s(P, R, s, G), border, N)
            last = res
            if not (np.all(np.isfinite(dx)) and np.isfinite(ds)) or _too_far(self.weight, dx, ds, reach):
                return None
            acc_x += dx
            acc_s += ds
            s = base.s + acc_s
            P, R = sys.move(P, R, dx, s)
        return None


def _largest_move(a: np.ndarray, b: np.ndarray) -> float:
    """The largest distance between a particle's positions in ``a`` and ``b`` (N, 3)."""
    return float(np.sqrt(((a - b) ** 2).sum(axis=1).max(initial=0.0)))


def _secant(lo: float, hi: float, f_lo: float, f_hi: float) -> float:
    """The zero of the line through ``(lo, f_lo)``, ``(hi, f_hi)``, kept within the bracket's middle 90%."""
    x = lo - f_lo * (hi - lo) / (f_hi - f_lo)
    return float(np.clip(x, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)))


def _too_far(weight: float, dx: np.ndarray, ds: float, reach: float) -> bool:
    """A corrector step longer than twice the predictor step ``reach`` (path metric): diverging, give up."""
    return float(np.sqrt(weight * dx @ dx + ds * ds)) > 2.0 * reach


def _bordered_step(solve, g: np.ndarray, gs: np.ndarray, border: Border, N: float) -> tuple[np.ndarray, float]:
    """Block elimination of ``[[K, G_s], [c_x^T, c_s]] (dx, ds) = -(g, N)`` with one factorisation."""
    ab = np.asarray(solve(np.column_stack([g, gs])))
    return _eliminate(ab[:, 0], ab[:, 1], border, N)


def _chord_step(chord: tuple, g: np.ndarray, border: Border, N: float) -> tuple[np.ndarray, float]:
    """The bordered step with the previous point's factorisation and ``b = K^-1 G_s`` (one solve)."""
    solve, b, _ = chord
    return _eliminate(np.asarray(solve(g)).ravel(), b, border, N)


def _eliminate(a: np.ndarray, b: np.ndarray, border: Border, N: float) -> tuple[np.ndarray, float]:
    """``ds = (c_x . a - N) / (c_s - c_x . b)``, ``dx = -a - b ds`` (``a = K^-1 g``, ``b = K^-1 G_s``)."""
    ds = (float(border.c_x @ a) - N) / (border.c_s - float(border.c_x @ b))
    return -a - b * ds, ds


class Tracer:
    """Follows one branch: predictor, corrector, step size, critical points (module docstring).

    Parameters
    ----------
    system : System
        The equations.
    options : Options
        Numerical options.
    weight : float
        The metric's weight ``w`` of the state part.
    stop : float
        The parameter value to end at.
    start : float
        The parameter value the path started at.
    """

    def __init__(self, system: System, options: Options, weight: float, stop: float, start: float) -> None:
        self.system, self.options, self.w = system, options, weight
        self.stop, self.start = stop, start
        self.direction = np.sign(stop - start)
        self.corrector = Corrector(system, options, weight)

    # --------------------------------------------------------------- tangent
    def finish(self, point: PointData, previous: np.ndarray, reuse: PointData | None = None) -> PointData:
        """Tangent at a converged point, oriented along ``previous``, and its inertia.

        Factorises ``K`` there (the inertia counted), or with ``reuse`` (the previous point,
        whose kept factorisation is still valid) solves for the tangent with that factorisation
        and leaves the inertia to be counted later (``counted = False``, provisionally
        ``reuse``'s): the tangent is then that of a nearby matrix, which only the predictor and
        the arclength row see, never the converged points.
        """
        sys = self.system
        spent = sys.factorizations
        if reuse is not None:
            solve, negative, token = reuse.chord[0], reuse.negative_modes, reuse.chord[2]
            G = point.gradient if point.gradient is not None else \
                sys.gradient_blocks(point.positions, point.orientations, point.s)
        else:
            solve, negative, G = sys.factorise(point.positions, point.orientations, point.s)
            token = sys.factorizations
        b = np.asarray(solve(sys.g_s(point.positions, point.orientations, point.s, G))).ravel()
        t = np.concatenate([-b, [1.0]]) / np.sqrt(self.w * b @ b + 1.0)
        if self.inner(t, previous) < 0:
            t = -t
        point.tangent, point.negative_modes, point.counted = t, negative, reuse is None
        point.factorizations += sys.factorizations - spent
        point.chord = (solve, b, token)
        point.gradient = None
        return point

    def count(self, point: PointData) -> None:
        """Factorise ``K`` at a recorded point whose inertia was not counted: its inertia (the tangent kept)."""
        sys = self.system
        spent, t0 = sys.factorizations, time.perf_counter()
        solve, negative, G = sys.factorise(point.positions, point.orientations, point.s)
        b = np.asarray(solve(sys.g_s(point.positions, point.orientations, point.s, G))).ravel()
        point.negative_modes, point.counted = negative, True
        point.factorizations += sys.factorizations - spent
        point.seconds += time.perf_counter() - t0
        point.chord = (solve, b, sys.factorizations)

    def reusable(self, point: PointData, new: PointData) -> bool:
        """May ``new`` (corrected from ``point``) skip its factorisation? Only while the kept
        factorisation is valid, the corrector needed at most ``REUSE_ITERATIONS`` chord steps, and fewer than
        ``inertia_every`` points since the last counted one."""
        sys = self.system
        if self.options.inertia_every <= 1 or point.chord is None or point.chord[2] != sys.factorizations:
            return False
        if new.iterations > REUSE_ITERATIONS or new.factorizations:
            return False
        return self.uncounted + 1 < self.options.inertia_every

    def inner(self, a: np.ndarray, b: np.ndarray) -> float:
        """The path metric ``w a_x . b_x + a_s b_s``."""
        return float(self.w * a[:-1] @ b[:-1] + a[-1] * b[-1])

    # -------------------------------------------------------------- one step
    def step(self, point: PointData, sigma: float, count: bool = True) -> PointData | None:
        """A predictor-corrector step of arclength ``sigma`` from ``point`` (None: not converged);
        ``count=False`` lets the new point skip its factorisation when :meth:`reusable`."""
        t = point.tangent
        border = Border(self.w * t[:-1], float(t[-1]), sigma)
        new = self.corrector.solve(point, sigma * t[:-1], sigma * float(t[-1]), border)
        if new is not None and not count and self.reusable(point, new):
            return self.finish(new, t, reuse=point)
        return self.finished(new, t)

    def land(self, point: PointData) -> PointData | None:
        """The point at ``s = stop`` exactly, predicted along the tangent (None: not converged)."""
        t = point.tangent
        ds = self.stop - point.s
        border = Border(np.zeros(len(t) - 1), 1.0, ds)
        new = self.corrector.solve(point, ds / t[-1] * t[:-1], ds, border)
        return self.finished(new, t)

    def finished(self, new: PointData | None, previous: np.ndarray) -> PointData | None:
        """:meth:`finish` a corrected point; None if there is none or ``K`` is singular there."""
        if new is None:
            return None
        try:
            return self.finish(new, previous)
        except FactorizationError:
            return None

    def overshoots(self, point: PointData, sigma: float) -> bool:
        """Would the predictor pass ``stop``?"""
        return self.direction * (point.s + sigma * point.tangent[-1] - self.stop) > 0

    # ------------------------------------------------------------- locating
    def locate(self, point: PointData, sigma: float) -> PointData | None:
        """Bracket the change of inertia between ``point`` (arclength 0) and its successor (``sigma``).

        Bisection on the inertia, accelerated by a safeguarded secant on the eigenvalue of ``K``
        nearest zero (:meth:`System.nearest_eigenvalue`, continuous across the change): a secant
        trial is used only when the two bracket ends' values have opposite signs, it is kept
        inside the middle 90% of the bracket, and a trial that did not halve the bracket is
        followed by a plain bisection, so at most twice the bisections are spent. The inertia
        alone decides the bracket. Stops when the bracket is below ``locate_tol * sigma``.

        Returns the converged point nearest past the change (None if no trial converged).
        """
        lo, hi, best, base = 0.0, sigma, None, point
        f_lo = f_hi = v = None
        bisect = True
        while hi - lo > self.options.locate_tol * sigma:
            width = hi - lo
            mid = _secant(lo, hi, f_lo, f_hi) if not bisect else 0.5 * (lo + hi)
            trial = self.step(base, mid)
            if trial is None or trial.negative_modes is None:
                break
            base = replace(point, chord=trial.chord)  # the last trial's factorisation serves the next one's chord steps
            f, v = self.system.nearest_eigenvalue(trial.chord[0], v)
            if trial.negative_modes == point.negative_modes:
                lo, f_lo = mid, f
            else:
                hi, f_hi, best = mid, f, trial
            bisect = (hi - lo) > 0.5 * width or f_lo is None or f_hi is None or f_lo * f_hi >= 0
        return best

    def kind(self, before: PointData, after: PointData) -> str:
        """``"limit"`` if ``s`` turns back between the points (``t_s`` changes sign), else ``"bifurcation"``."""
        return "limit" if before.tangent[-1] * after.tangent[-1] < 0 else "bifurcation"

    # ----------------------------------------------------------------- trace
    def trace(self, first: PointData, sigma: float, progress=None) -> tuple[list, list, str]:
        """Follow the branch from ``first``; ``(points, critical, message)``.

        ``critical`` lists ``(index, kind)`` of the located critical points in ``points``.
        """
        points, critical = [first], []
        self.uncounted = 0
        message = f"max_points={self.options.max_points} reached"
        clock = time.perf_counter()
        with progress_bar(self.options.max_points, "continuation", quiet=progress is False) as bar:
            bar.update(1)
            while len(points) < self.options.max_points:
                point = points[-1]
                landing = self.overshoots(point, sigma)
                new = self.land(point) if landing else self.step(point, sigma, count=False)
                if new is None:
                    sigma *= 0.5
                    if sigma < self.options.min_step:
                        message = f"step size fell below min_step at s = {point.s:.6g} (corrector failed)"
                        break
                    continue
                used = (self.stop - point.s) / point.tangent[-1] if landing else sigma
                new.seconds = time.perf_counter() - clock
                self.record(points, critical, new, used)
                clock = time.perf_counter()
                bar.update(1)
                bar.set_postfix_str(f"s={new.s:.4g}")
                if self.options.stable_only and any(p.negative_modes for p in points):
                    s_lost = self.truncate(points, critical)
                    message = f"lost stability at s = {s_lost:.6g} (stable_only)"
                    break
                if landing:
                    message = "reached stop"
                    break
                if self.direction * (self.start - new.s) > abs(self.stop - self.start):
                    message = f"turned back beyond start by more than |stop - start| (s = {new.s:.6g})"
                    break
                sigma = self.adapt(sigma, new.iterations)
        return points, critical, message

    def record(self, points: list, critical: list, new: PointData, sigma: float) -> None:
        """Append ``new`` (reached by a step of arclength ``sigma``). When its inertia is counted
        and differs from the last counted point's, the points in between that were not counted
        are counted in order, and every change between two neighbours is located (bisection) and
        its critical point inserted there."""
        new.step_length = sigma
        points.append(new)
        if not new.counted:
            self.uncounted += 1
            return
        self.uncounted = 0
        last = len(points) - 2
        while last > 0 and not points[last].counted:
            last -= 1
        if _same_inertia(points[last], new):
            for p in points[last + 1 : -1]:
                p.negative_modes = new.negative_modes  # confirmed: no change in between (assumed)
            return
        j = last + 1
        while j < len(points):
            if not points[j].counted:
                self.count(points[j])
            if not _same_inertia(points[j - 1], points[j]):
                j = self.insert_located(points, critical, j)
                if self.options.stable_only:  # the first loss of stability is all that is wanted
                    return
            j += 1

    def insert_located(self, points: list, critical: list, j: int) -> int:
        """Locate the change of inertia between ``points[j - 1]`` and ``points[j]``, insert the
        located point before ``points[j]`` and list it in ``critical``; the index of ``points[j]`` after."""
        before, after = points[j - 1], points[j]
        spent, t0 = self.system.factorizations, time.perf_counter()
        if after.chord is not None and after.chord[2] == self.system.factorizations:
            before = replace(before, chord=after.chord)  # the first trial's chord steps: the kept factorisation
        found = self.locate(before, after.step_length)
        kind = self.kind(before, after)
        if found is None:
            critical.append((j, kind))
            return j
        found.factorizations = self.system.factorizations - spent
        found.seconds = time.perf_counter() - t0
        found.step_length = after.step_length
        points.insert(j, found)
        critical.append((j, kind))
        return j + 1

    def truncate(self, points: list, critical: list) -> float:
        """``stable_only``: drop the points after the first unstable one (after the first two
        when it is a located critical point: it and the point past it, as they were reached);
        the parameter of the last point kept."""
        first = next((i for i, p in enumerate(points) if p.negative_modes), len(points) - 1)
        keep = first + 2 if any(i == first for i, _ in critical) else first + 1
        del points[keep:]
        critical[:] = [(i, kind) for i, kind in critical if i < keep]
        return points[-1].s

    def adapt(self, sigma: float, iterations: int) -> float:
        """The next step: longer after easy corrections, shorter after hard ones."""
        factor = {0: 2.0, 1: 2.0, 2: 2.0, 3: 1.5, 4: 1.2, 5: 1.0, 6: 0.8}.get(iterations, 0.5)
        return float(np.clip(sigma * factor, self.options.min_step, self.options.max_step))


# ----------------------------------------------------------------------- entry
def continuation(tissue, loads_at: Callable[[float], Loads], start: float, stop: float, *,
                 step: float | None = None, max_points: int = 500, stable_only: bool = False,
                 workspace: Workspace | None = None, progress: bool | None = None,
                 measure: Callable | None = None, tol: float = 1e-10, planar: bool | None = False,
                 linear_solver: str = "auto", max_corrector: int = 12, locate_tol: float = 1e-4,
                 threads: int | str | None = "auto", inertia_every: int = INERTIA_EVERY):
    """Follow the equilibria of ``tissue`` under ``loads_at(s)`` from ``s = start`` towards ``stop``.

    Pseudo-arclength continuation of ``grad Pi(x; s) = 0`` (``Pi`` of
    ``docs/design.md``; equilibrium as in the paper's section "Mechanical
    equilibrium", eqs ``relaxF``, ``relaxM``) with a tangent predictor, a
    Newton corrector on the bordered system (one factorisation of the
    stiffness matrix per iteration) and adaptive steps; the stability of
    every point from the inertia of its factorisation; limit points and
    bifurcations located by bisection (module docstring).

    Parameters
    ----------
    tissue : Tissue
        The start (not modified); the path's first point is its equilibrium
        under ``loads_at(start)`` (:func:`equitissue.equilibrate`, next to it).
    loads_at : callable
        ``loads_at(s) -> Loads``: the loads at parameter ``s`` (forces times
        ``s``, ``scenes.stretch(tissue, -s)``, ...). Every value must hold the
        same coordinates (the parameter moves loads and targets, not constraints).
    start, stop : float
        Parameter range; the path ends at ``stop`` exactly when it gets there.
    step : float, optional
        First parameter increment (same sign as ``stop - start`` or its magnitude);
        default ``(stop - start) / 25``. Arclength steps then adapt between
        ``step / 1000`` and ``4 step`` (in the path metric); the first is shorter where
        ``step``'s predictor would move a particle by more than ``MAX_PREDICTOR_MOVE`` cell
        sizes, and the smallest 1/1000 of it.
    max_points : int, default 500
        Most points recorded (located critical points included).
    stable_only : bool, default False
        Stop at the first unstable point (after locating where stability was lost).
    workspace : Workspace, optional
        Layout, solver and symbolic analysis kept between calls.
    progress : bool, optional
        False: no progress bar; None/True: a bar on a terminal (:mod:`equitissue.io.progress`).
    measure : callable, optional
        ``measure(tissue) -> float`` per point; default the mean displacement
        of the loaded particles along their load (:func:`~.path.default_measure`).
    tol : float, default 1e-10
        Corrector tolerance: max over particles of ``|F_i|``, ``|M_i|`` (``F0``).
    planar : bool or None, default False
        Unknowns: six per particle (False: out-of-plane buckling is seen),
        planar ``(x, y, theta_z)`` (True) or detected (None).
    linear_solver : str, default "auto"
        A direct backend (``"cholmod"``, ``"superlu"``); AMG cannot count the inertia.
    max_corrector : int, default 12
        Most corrector iterations per point (chord steps on the previous point's
        factorisation, then Newton steps).
    locate_tol : float, default 1e-4
        Bisection stops when the bracket is below this fraction of the step.
    threads : int, "auto" or None
        BLAS/OpenMP threads, as in :func:`equitissue.equilibrate` (``"auto"``:
        one below ``threads.SINGLE_THREAD_BELOW`` unknowns).
    inertia_every : int, default ``INERTIA_EVERY``
        Factorise (count the inertia) at least every this many points. In between, a point
        whose corrector converged in one chord step keeps the previous factorisation for its
        tangent; its inertia is that of the next counted point when it equals the last counted
        one's, else the skipped points are counted in order and each change is located as
        usual. 1: factorise at every point.

    Returns
    -------
    Path
        ``parameter``, ``measure``, ``stable``, ``negative_modes``,
        ``limit_points``, ``bifurcations``, lazy ``states``, ``branch(i)``;
        see :class:`~.path.Path`.

    Raises
    ------
    ValueError
        A bad argument (named), loads that change which coordinates are
        held, or a non-direct linear solver.
    ConvergenceError
        No equilibrium at ``start`` (Newton did not converge), or its
        stiffness matrix is singular (e.g. a free body whose rotations only
        the loads stiffen, at zero load: start at a non-zero load or hold it).
    NoEquilibriumError
        A free body carries a net load.
    """
    start, stop, sigma_step = _check_arguments(tissue, loads_at, start, stop, step, max_points, tol, measure)
    if isinstance(inertia_every, bool) or not isinstance(inertia_every, int | np.integer) or inertia_every < 1:
        raise ValueError(f"inertia_every must be an integer >= 1, not {inertia_every!r}")
    tissue.validate()
    first_loads, last_loads = loads_at(start), loads_at(stop)
    for name, value in (("loads_at(start)", first_loads), ("loads_at(stop)", last_loads)):
        if not isinstance(value, Loads):
            raise TypeError(f"{name} returned {type(value).__name__}, not Loads")
        value.check(tissue)
    if planar is None:
        planar = dofs.is_planar(tissue, first_loads) and dofs.is_planar(tissue, last_loads)
    with limited(for_unknowns(tissue.n_particles * (3 if planar else 6), threads)):
        system = System(tissue, loads_at, bool(planar), linear_solver, workspace or Workspace(), last_loads,
                        abs(stop - start))
        _check_soft_rotations(system, first_loads, start)
        options = Options(tol, max_corrector, 0.0, 0.0, locate_tol, int(max_points), bool(stable_only),
                          int(inertia_every))
        return _trace(tissue, system, start, stop, sigma_step, linear_solver, options, progress, measure,
                      first_loads, last_loads)


def _trace(tissue, system: System, start: float, stop: float, sigma_step: float, linear_solver: str,
           options: Options, progress, measure, first_loads: Loads, last_loads: Loads):
    """The first point, the metric and the trace of :func:`continuation`; the :class:`~.path.Path`."""
    from .path import Path, default_measure

    first = _first_point(tissue, system, start, options.tol, linear_solver)
    weight = _weight(first, _extent(first.positions, system.cell_size))
    sigma = abs(sigma_step) * np.sqrt(weight * first.tangent[:-1] @ first.tangent[:-1] / first.tangent[-1] ** 2 + 1.0)
    tracer = Tracer(system, options, weight, stop, start)
    first = tracer.finish(first, np.concatenate([np.zeros(system.n), [np.sign(stop - start)]]))
    opening = _opening_step(system, first, sigma)
    options.min_step, options.max_step = opening / 1000.0, 4.0 * sigma
    points, critical, message = tracer.trace(first, opening, progress)
    measure = measure or default_measure(tissue, first_loads, last_loads)
    return Path.from_points(tissue, points, critical, message, measure, tracer, sigma)


def _check_soft_rotations(system: System, loads: Loads, s: float) -> None:
    """Refuse a start where a free body's rigid rotations, stiffened only by its dead loads
    (:class:`~.dofs.SoftRotation`), carry no load: ``K`` is singular there and the tangent arbitrary."""
    for group in system.soft:
        if not np.any(loads.forces[group.members]):
            raise ValueError(f"at start = {s!r} the free body of particles {group.members[:5].tolist()}... carries "
                             "no load, but only its loads stiffen its rigid rotations: the stiffness matrix is "
                             "singular there; start the path at a non-zero load, or hold the body "
                             "(scenes.stretch, scenes.clamp)")


def _first_point(tissue, system: System, s: float, tol: float, linear_solver: str) -> PointData:
    """The equilibrium at ``s`` next to ``tissue`` (Newton, :func:`equitissue.equilibrate`),
    with a provisional tangent ``(z, 1)`` unnormalised (the metric's weight is set from it)."""
    from .equilibrate import equilibrate

    result = equilibrate(tissue, system.loads(s), tol=tol, planar=system.planar, linear_solver=linear_solver,
                         stability=False)
    if not result.converged:
        raise ConvergenceError(f"no equilibrium at start = {s!r}: {result.message}", result)
    P, R = result.tissue.positions, result.tissue.orientations
    try:
        solve, negative, G = system.factorise(P, R, s)
    except FactorizationError as exc:
        raise ConvergenceError(f"the stiffness matrix at start = {s!r} is singular ({exc}); a free body "
                               "whose rigid rotations only the loads stiffen is singular at zero load: start "
                               "at a non-zero load, or hold it (scenes.stretch, scenes.clamp)", result) from None
    z = -np.asarray(solve(system.g_s(P, R, s, G))).ravel()
    return PointData(P.copy(), R.copy(), s, np.concatenate([z, [1.0]]), negative, system.residual(G))


def _weight(first: PointData, extent: float) -> float:
    """``w = 1 / |z_0|^2``: the start's tangent at 45 degrees in the path metric (1 if ``z_0 = 0``),
    but at least ``1 / (n extent^2)`` (``n`` unknowns): where the start's linear response moves the
    tissue by more than its own size (rms), as a soft plate's from flat, which its membrane then
    stiffens, the path's first steps would otherwise all lie along ``z_0``, none of them a step
    of the corrector's size, and the continuation could not leave the start."""
    z = first.tangent[:-1]
    zz = float(z @ z)
    if zz <= 1e-300:
        return 1.0
    return max(1.0 / zz, 1.0 / (len(z) * extent * extent))


def _opening_step(system: System, first: PointData, sigma: float) -> float:
    """The first step: ``sigma``, or shorter where its predictor would move a particle by more
    than ``MAX_PREDICTOR_MOVE`` cell sizes (a nearly singular start: the steps then adapt
    from this one, down to 1/1000 of it, up to ``4 sigma``)."""
    t = first.tangent
    P, _ = system.move(first.positions, first.orientations, sigma * t[:-1], first.s + sigma * float(t[-1]))
    reach = _largest_move(P, first.positions)
    allowed = MAX_PREDICTOR_MOVE * system.cell_size
    return sigma if reach <= allowed else sigma * allowed / reach


def _extent(positions: np.ndarray, cell_size: float) -> float:
    """The tissue's size: its largest extent along x, y or z (at least one cell size)."""
    return max(float(np.ptp(positions, axis=0).max(initial=0.0)), cell_size)


def _check_arguments(tissue, loads_at, start, stop, step, max_points, tol, measure) -> tuple[float, float, float]:
    """Reject bad arguments with errors that name them; ``(start, stop, step)`` as floats."""
    require_tissue(tissue, "continuation")
    if not callable(loads_at):
        raise TypeError("loads_at must be a callable loads_at(s) -> Loads")
    if measure is not None and not callable(measure):
        raise TypeError("measure must be a callable measure(tissue) -> float, or None")
    for name, value in (("start", start), ("stop", stop)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer) \
                or not np.isfinite(value):
            raise ValueError(f"{name} must be a finite number, not {value!r}")
    start, stop = float(start), float(stop)
    if start == stop:
        raise ValueError(f"start and stop must differ (both {start!r})")
    if step is None:
        step = (stop - start) / 25.0
    if not (isinstance(step, int | float | np.floating | np.integer) and np.isfinite(step) and step != 0):
        raise ValueError(f"step must be a finite non-zero number, not {step!r}")
    if np.sign(step) != np.sign(stop - start) and step < 0:
        raise ValueError(f"step {step!r} points away from stop ({start!r} -> {stop!r})")
    if abs(step) > abs(stop - start):
        raise ValueError(f"step {step!r} is longer than the range |stop - start| = {abs(stop - start)!r}")
    if isinstance(max_points, bool) or not isinstance(max_points, int | np.integer) or max_points < 2:
        raise ValueError(f"max_points must be an integer >= 2, not {max_points!r}")
    if not (isinstance(tol, int | float | np.floating) and np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a finite number > 0, not {tol!r}")
    return start, stop, float(step)


# ------------------------------------------------------------------ branching
def null_mode(system: System, point: PointData, sweeps: int = 12) -> np.ndarray:
    """The eigenvector of ``K``'s eigenvalue nearest zero at ``point`` (inverse iteration), unit length.

    Parameters
    ----------
    system : System
        The equations.
    point : PointData
        A point next to a bifurcation (``K`` nearly singular there).
    sweeps : int
        Inverse-iteration sweeps on the one factorisation.

    Returns
    -------
    ndarray (n,)
    """
    solve, _, _ = system.factorise(point.positions, point.orientations, point.s)
    v = np.random.default_rng(0).standard_normal(system.n)
    for _ in range(sweeps):
        v[system.clamp] = 0.0
        v = np.asarray(solve(v)).ravel()
        v /= np.linalg.norm(v)
    return v


def _tracer_for(path, loads_at, max_points: int | None, stable_only: bool | None) -> Tracer:
    """The path's tracer (options as the path's), rebuilt from ``loads_at`` for a loaded path."""
    old = path._tracer
    if loads_at is None and old is None:
        raise ValueError("this path was read from a file: branch(..., loads_at=...) needs the loads function")
    if loads_at is None:
        system, options, weight = old.system, old.options, old.w
    else:
        meta = path.meta
        start, stop = meta["start"], meta["stop"]
        system = System(path.reference, loads_at, bool(meta["planar"]), "auto", Workspace(), loads_at(stop),
                        abs(stop - start))
        sigma = meta["sigma"]
        options = Options(meta["tol"], 12, sigma / 1000.0, 4.0 * sigma, 1e-4, 500, False)
        weight = meta["weight"]
    if max_points is not None:
        options = replace(options, max_points=int(max_points))
    if stable_only is not None:
        options = replace(options, stable_only=bool(stable_only))
    return Tracer(system, options, weight, path.meta["stop"], path.meta["start"])


def branch_paths(path, i: int, directions, loads_at, max_points, step, progress, measure, stable_only=None) -> list:
    """The branches bifurcating at point ``i`` of ``path`` (:meth:`~.path.Path.branch`)."""
    from .path import Path, default_measure

    tracer = _tracer_for(path, loads_at, max_points, stable_only)
    system = tracer.system
    state = path.state(i)
    along = np.concatenate([np.zeros(system.n), [np.sign(tracer.stop - tracer.start)]])
    point = tracer.finish(PointData(state.positions, state.orientations, float(path.parameter[i]), along, None,
                                    0.0), along)
    phi = null_mode(system, point)
    tx = point.tangent[:-1]
    phi -= (phi @ tx) / max(tx @ tx, 1e-300) * tx
    T = phi / np.sqrt(tracer.w * phi @ phi)
    sigma = float(step) if step is not None else float(path.meta["sigma"])
    if measure is None:
        measure = getattr(path, "_measure", None) or default_measure(
            path.reference, system.loads(tracer.start), system.loads(tracer.stop))
    out = []
    with limited(for_unknowns(system.n, "auto")):
        for d in directions:
            first = _first_on_branch(tracer, point, d * T, sigma)
            points, critical, message = tracer.trace(first, sigma, progress)
            critical = [(j + 1, kind) for j, kind in critical]
            out.append(Path.from_points(path.reference, [point, *points], critical, message, measure, tracer,
                                        sigma))
    return out


def _first_on_branch(tracer: Tracer, point: PointData, T: np.ndarray, sigma: float) -> PointData:
    """The corrector's point on the hyperplane ``w T . dx = sigma`` (halving ``sigma`` up to 12 times)."""
    for _ in range(13):
        border = Border(tracer.w * T, 0.0, sigma)
        new = tracer.corrector.solve(point, sigma * T, 0.0, border)
        if new is not None:
            return tracer.finish(new, np.concatenate([T, [0.0]]))
        sigma *= 0.5
    raise ConvergenceError(f"no point found on the branch at s = {point.s:.6g} along the null mode")
