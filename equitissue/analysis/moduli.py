"""Macroscopic elastic moduli measured on equilibria (paper section "Elastic parameters").

Every modulus is the inverse slope of a linear fit of a deformation against
the load over a continuation of equilibria (each load step warm-started from
the previous equilibrium, one :class:`equitissue.Workspace` for the whole
series). Every equilibrium must converge: the solves use
``raise_on_failure=True``, so an unconverged point is never fitted.

Conventions (lengths in the sheet's unit, the mean cell size; forces in model
units, ``F0 = k3 d0`` from :func:`equitissue.force_unit`). The stripes are
those of :func:`equitissue.scenes.stripes` on the *reference* (undeformed)
tissue, so the same particles are followed through the continuation.

* Uniaxial tension (eqs ``uniax``, ``extforce``): ``L`` is the distance
  between the mean x of the two loaded stripes; ``W`` is the distance between
  the mean y of the particles in the lowest and highest 10% of the y-extent,
  taken among the particles of the middle band (central 50% of the x-extent).
  Stress ``sigma = F / W_s`` with ``W_s`` the y-extent of the reference
  sample; strains ``eps_L = dL / L0``, ``eps_W = dW / W0``.
  ``E2D = 1/a``, ``nu2D = b/a`` with ``a``, ``b`` the slopes of ``eps_L``
  and ``-eps_W`` against ``sigma`` (least squares with intercept). For a
  square sample with ``L0 = W_s = L`` this is the paper's
  ``E2D = F/dL = 1/a``, ``nu2D = -dW/dL = b/a``. Also reported: the same
  moduli with ``L`` measured between the mean x of two bands at 20-30% and
  70-80% of the x-extent, away from the loads (``E2D_middle``,
  ``nu2D_middle``): the uniform-stress part of the sample.
* In-plane shear: ``dx`` is the change of the difference of the mean x of the
  two loaded stripes (loaded along y), ``H0`` the distance between their mean
  y; ``gamma = dx / H0`` against ``tau = F / L_s`` (``L_s`` the x-extent):
  ``G2D = 1/c``, the paper's ``G2D = F/dx`` for a square sample.
* Plate bending (eq ``flex``): ``z`` is the mean z-displacement of the loaded
  (rightmost 10%) stripe, the lever arm ``ell`` the distance from the clamp
  edge (largest x of the clamped stripe) to the mean x of the loaded stripe;
  ``EI = ell^3 / (3 c)`` with ``c`` the slope of ``z`` against ``F``.
  Effective thickness: ``w = sqrt(12 EI / (E2D W_s))`` (from ``I = W w^3/12``
  and ``E = E2D / w``), the paper's ``w = 2 L sqrt(F / (E2D z))`` when
  ``ell = W_s = L``.

These fits over the paper's load range are secant moduli, and that range is
not small strain for soft sheets. Tangent (zero-load) moduli come from the
exact linear response of the stress-free sample instead, one solve with the
stress-free stiffness matrix per load case and no load stepping
(:func:`tangent_uniaxial_moduli`, :func:`tangent_shear_modulus`; for bending
``EI_linear`` of :func:`bending_modulus`), read with the same gauges and with
an affine gauge (:func:`affine_strain`) over the central band, across which
the mean stress is known exactly by force balance. On the triangular lattice
the affine gauge's ``E2D`` is exact up to the sample-width convention
(``studies/RESULTS.md``).

Exact derivatives of every modulus with respect to ``k1``, ``k2``, ``k3``
(``sensitivities=...``) come from the derivatives of the equilibria,
``dx/dk = -K^-1 d(grad Pi)/dk`` (:mod:`equitissue.analysis.sensitivity`),
pushed through the gauges and the linear fits (which are linear in the
measured deformations).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .. import scenes
from ..errors import require_tissue
from ..loads import Loads
from ..solvers import dofs
from ..solvers.equilibrate import equilibrate
from ..solvers.newton import Workspace
from ..solvers.result import Equilibrium
from .sensitivity import PARAMETERS, equilibrium_sensitivity, linear_response, sensitivity_series  # noqa: F401

# PARAMETERS and equilibrium_sensitivity are importable from here as before the split (module .sensitivity).

__all__ = [
    "FIT_MAX_LOAD",
    "bending_modulus",
    "continuation",
    "cubic_profile",
    "effective_thickness",
    "linear_fit",
    "load_steps",
    "affine_strain",
    "shear_modulus",
    "tangent_shear_modulus",
    "tangent_uniaxial_moduli",
    "uniaxial_moduli",
]

#: Upper end of the paper's fitting range ``0 < F/F0 <= 3.2`` (after eq ``uniax``).
FIT_MAX_LOAD = 3.2

Scene = Callable[[object, float], Loads]


# --------------------------------------------------------------------------
# Continuation and fits
# --------------------------------------------------------------------------
def load_steps(n: int = 8, max_load: float = FIT_MAX_LOAD) -> np.ndarray:
    """``n`` equally spaced loads ``F/F0`` in ``(0, max_load]``.

    The default range is the paper's fitting range ``0 < F/F0 <= 3.2`` (after
    eq ``uniax``).

    Parameters
    ----------
    n : int, default 8
        Number of loads.
    max_load : float, default FIT_MAX_LOAD (3.2)
        Largest load, in units of ``F0 = k3 d0``.

    Returns
    -------
    ndarray (n,)
        ``max_load * (1, 2, ..., n) / n``, dimensionless (multiply by
        :func:`equitissue.force_unit` for model forces).
    """
    return max_load * np.arange(1, n + 1) / n


#: Arguments of :func:`equitissue.equilibrate` that :func:`continuation` sets itself, and why.
SET_BY_MEASUREMENT = {
    "loads": "each solve's loads are the scene's at its force (pass the scene and the forces instead)",
    "raise_on_failure": "a point that does not converge always raises ConvergenceError",
}


def _check_options(options: dict, where: str) -> None:
    """Raise ``TypeError`` naming ``where`` if ``options`` hold one of :data:`SET_BY_MEASUREMENT`."""
    fixed = sorted(set(options) & set(SET_BY_MEASUREMENT))
    if fixed:
        raise TypeError(f"{where}: {fixed[0]!r} is set by the measurement, not an option: "
                        f"{SET_BY_MEASUREMENT[fixed[0]]}")


def continuation(tissue, scene: Scene, forces: Sequence[float], *, workspace: Workspace | None = None,
                 tol: float | Sequence[float] = 1e-10, **options) -> list[Equilibrium]:
    """Equilibria under ``scene(tissue, F)`` for each ``F`` in ``forces``.

    Each solve starts from the previous equilibrium (continuation) and reuses
    one :class:`~equitissue.Workspace` (sparsity pattern, symbolic
    factorisation). Loads are built on the reference ``tissue``.

    Parameters
    ----------
    tissue : Tissue
        The reference (usually stress-free) sample; not modified.
    scene : callable
        ``scene(tissue, F) -> Loads``, e.g. :func:`equitissue.scenes.uniaxial`;
        called with the reference tissue so the same particles stay loaded.
    forces : sequence of float
        The loads ``F`` in order, in model units (``F0 = k3 d0``).
    workspace : Workspace, optional
        Shared solver state; default a new one for the series.
    tol : float or sequence of float, default 1e-10
        Residual tolerance of each solve (force units ``F0``), one value or
        one per load.
    **options
        Passed to :func:`equitissue.equilibrate` (not those of :data:`SET_BY_MEASUREMENT`).

    Returns
    -------
    list of Equilibrium
        One converged equilibrium per load, in order.

    Raises
    ------
    ConvergenceError
        If any step does not converge (never returns an unconverged point).
    TypeError
        An option is one the measurement sets itself (:data:`SET_BY_MEASUREMENT`).
    """
    require_tissue(tissue, "continuation")
    _check_options(options, "continuation")
    ws = Workspace() if workspace is None else workspace
    tols = np.broadcast_to(np.asarray(tol, float), (len(forces),))
    current, out = tissue, []
    for force, step_tol in zip(forces, tols, strict=True):
        result = equilibrate(current, scene(tissue, float(force)), tol=float(step_tol), workspace=ws,
                             raise_on_failure=True, **options)
        out.append(result)
        current = result.tissue
    return out


def linear_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Least-squares line ``y = s x + c``.

    Parameters
    ----------
    x, y : array_like (n,)
        Abscissae (at least two distinct values) and ordinates, any units.

    Returns
    -------
    slope, r2 : float
        Slope (units of ``y`` per unit of ``x``) and coefficient of
        determination (1 when ``y`` is constant).
    weights : ndarray
        ``slope = weights @ y`` (used to differentiate the fit exactly).
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    dx = x - x.mean()
    weights = dx / float(dx @ dx)
    slope = float(weights @ y)
    resid = y - y.mean() - slope * dx
    ss = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float(resid @ resid) / ss if ss > 0 else 1.0
    return slope, r2, weights


def _extent(tissue, axis: int) -> tuple[float, float]:
    c = tissue.positions[:, axis]
    return float(c.min()), float(c.max())


def _band(tissue, axis: int, lo_frac: float, hi_frac: float, subset: np.ndarray | None = None) -> np.ndarray:
    """Particles (of ``subset``) whose coordinate lies in the given fraction of the extent."""
    lo, hi = _extent(tissue, axis)
    idx = np.arange(tissue.n_particles) if subset is None else subset
    c = tissue.positions[idx, axis]
    return idx[(c >= lo + lo_frac * (hi - lo)) & (c <= lo + hi_frac * (hi - lo))]


def _gap(positions: np.ndarray, low: np.ndarray, high: np.ndarray, axis: int) -> float:
    return float(positions[high, axis].mean() - positions[low, axis].mean())


# --------------------------------------------------------------------------
# Uniaxial tension (Fig. 2)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class UniaxialGauge:
    """Particle sets defining ``L``, ``W`` and the middle gauge (module docstring).

    Attributes
    ----------
    low, high : ndarray of int
        The loaded stripes (x).
    bottom, top : ndarray of int
        Lowest and highest 10% in y of the middle band (central 50% in x).
    mid_low, mid_high : ndarray of int
        Bands at 20-30% and 70-80% of the x-extent (middle gauge).
    width : float
        y-extent ``W_s`` of the reference sample, in cell sizes.
    """

    low: np.ndarray
    high: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    mid_low: np.ndarray
    mid_high: np.ndarray
    width: float

    @classmethod
    def of(cls, tissue, fraction: float = 0.1) -> UniaxialGauge:
        """The gauge of the reference ``tissue`` for stripes of width ``fraction``.

        Parameters
        ----------
        tissue : Tissue
            The reference (undeformed) sample.
        fraction : float, default 0.1
            Width of the loaded stripes (:func:`equitissue.scenes.stripes`).

        Returns
        -------
        UniaxialGauge
        """
        low, high = scenes.stripes(tissue, "x", fraction)
        middle = _band(tissue, 0, 0.25, 0.75)
        lo, hi = _extent(tissue, 1)
        return cls(low, high, _band(tissue, 1, 0.0, fraction, middle), _band(tissue, 1, 1 - fraction, 1.0, middle),
                   _band(tissue, 0, 0.2, 0.3), _band(tissue, 0, 0.7, 0.8), hi - lo)

    def lengths(self, positions: np.ndarray) -> np.ndarray:
        """``(L, W, L_middle)`` at these positions.

        Parameters
        ----------
        positions : ndarray (N, 3)
            Particle positions, in cell sizes.

        Returns
        -------
        ndarray (3,)
            The three gauge lengths, in cell sizes.
        """
        return np.array([_gap(positions, self.low, self.high, 0), _gap(positions, self.bottom, self.top, 1),
                         _gap(positions, self.mid_low, self.mid_high, 0)])


def _default_forces(tissue, forces) -> np.ndarray:
    f = load_steps() * scenes.force_unit(tissue) if forces is None else np.asarray(forces, float)
    if f.ndim != 1 or len(f) < 2 or np.any(f <= 0):
        raise ValueError("forces must be at least two positive loads (total force per side)")
    return f


def uniaxial_moduli(tissue, forces: Sequence[float] | None = None, *, equilibria: Sequence[Equilibrium] | None = None,
                    fraction: float = 0.1, workspace: Workspace | None = None, tol: float = 1e-10,
                    sensitivities: Sequence[str] = (), **options) -> dict:
    """2D Young's modulus and Poisson's ratio from uniaxial tension (Fig. 2, eqs after ``uniax``).

    Parameters
    ----------
    tissue : Tissue
        Stress-free reference sample.
    forces : sequence of float, optional
        Total force per side at each step (model units). Default
        ``F/F0 = 0.4, 0.8, ..., 3.2``: the paper's range ``0 < F/F0 <= 3.2``.
    equilibria : sequence of Equilibrium, optional
        Precomputed converged equilibria at ``forces`` (else computed by
        :func:`continuation` with ``scenes.uniaxial``).
    fraction : float, default 0.1
        Width of the loaded stripes (eq ``uniax``: ``x < 0.1 L``, ``x > 0.9 L``).
    workspace : Workspace, optional
        Shared solver state for the continuation.
    tol : float, default 1e-10
        Residual tolerance of each solve (force units ``F0``).
    sensitivities : sequence of {"k1", "k2", "k3"}
        Also return exact derivatives ``dE2D_dk1``, ``dnu2D_dk1``, ... at
        fixed forces (:func:`equilibrium_sensitivity`).
    **options
        Passed to :func:`equitissue.equilibrate` (e.g. ``planar=False``).

    Returns
    -------
    dict
        ``E2D``, ``nu2D`` (gauge of the loaded stripes), ``E2D_middle``,
        ``nu2D_middle`` (middle gauge), ``r2_L``, ``r2_W`` (fit quality),
        ``max_strain``, ``L0``, ``W0``, ``width``, ``forces``, ``strain_L``,
        ``strain_W``, ``iterations``, ``planar`` and ``dofs`` (of the solves);
        plus the requested derivatives. ``E2D`` is a force per length (units
        of ``k3``; ``E2D ~ k3`` for ``k1 << k3``), ``nu2D`` is dimensionless,
        lengths are in cell sizes.

    Raises
    ------
    ValueError
        ``forces`` are not at least two positive loads, or a stripe is empty.
    ConvergenceError
        An equilibrium of the continuation did not converge.
    """
    require_tissue(tissue, "uniaxial_moduli")
    _check_options(options, "uniaxial_moduli")
    f = _default_forces(tissue, forces)
    gauge = UniaxialGauge.of(tissue, fraction)
    if equilibria is None:
        equilibria = continuation(tissue, lambda t, F: scenes.uniaxial(t, F, fraction), f,
                                  workspace=workspace, tol=tol, **options)
    ref = gauge.lengths(tissue.positions)
    strain = np.array([gauge.lengths(eq.tissue.positions) / ref - 1.0 for eq in equilibria])
    sigma = f / gauge.width
    a, r2_L, wts = linear_fit(sigma, strain[:, 0])
    b, r2_W, _ = linear_fit(sigma, -strain[:, 1])
    a_mid, _, _ = linear_fit(sigma, strain[:, 2])
    out = dict(E2D=1.0 / a, nu2D=b / a, E2D_middle=1.0 / a_mid, nu2D_middle=b / a_mid, r2_L=r2_L, r2_W=r2_W,
               max_strain=float(np.abs(strain[:, :2]).max()), L0=float(ref[0]), W0=float(ref[1]),
               width=gauge.width, forces=f.tolist(), strain_L=strain[:, 0].tolist(),
               strain_W=strain[:, 1].tolist(), iterations=int(sum(eq.iterations for eq in equilibria)),
               planar=bool(equilibria[0].planar), dofs=int(equilibria[0].dofs))
    if sensitivities:
        loads = [scenes.uniaxial(tissue, float(F), fraction) for F in f]
        dL = sensitivity_series(equilibria, loads, sensitivities,
                             lambda dr: _gap(dr, gauge.low, gauge.high, 0) / ref[0])
        dW = sensitivity_series(equilibria, loads, sensitivities,
                             lambda dr: -_gap(dr, gauge.bottom, gauge.top, 1) / ref[1])
        for name in sensitivities:
            da, db = float(wts @ dL[name]), float(wts @ dW[name])
            out[f"dE2D_d{name}"] = -da / a**2
            out[f"dnu2D_d{name}"] = (db * a - b * da) / a**2
    return out


def affine_strain(dr: np.ndarray, ref: np.ndarray, region: np.ndarray) -> np.ndarray:
    """In-plane strain of the affine displacement field closest to ``dr`` over ``region``.

    Least squares ``dr_i = A (r_i - r_c) + c`` over the particles of
    ``region`` (x, y components), strain ``(A + A^T) / 2``. Linear in
    ``dr``, so it also applies to derivatives of displacements.

    Parameters
    ----------
    dr : ndarray (N, 3)
        Displacements, in cell sizes.
    ref : ndarray (N, 3)
        Reference positions, in cell sizes.
    region : ndarray of int
        Particles of the gauge region (at least three, not collinear).

    Returns
    -------
    ndarray (2, 2)
        Symmetric strain tensor ``eps_xx, eps_xy; eps_xy, eps_yy``, dimensionless.
    """
    X = ref[region, :2] - ref[region, :2].mean(axis=0)
    M = np.column_stack([X, np.ones(len(region))])
    coef, *_ = np.linalg.lstsq(M, dr[region, :2], rcond=None)
    A = coef[:2].T  # A[i, j] = d u_i / d x_j
    return 0.5 * (A + A.T)


def _tangent_response(tissue, loads: Loads) -> np.ndarray:
    """Displacements per unit of the load of ``loads`` at the stress-free state (rigid modes removed)."""
    dr, _ = linear_response(tissue, loads, pin_rigid=True)
    return dr


def tangent_uniaxial_moduli(tissue, fraction: float = 0.1, region: tuple[float, float] = (0.25, 0.75)) -> dict:
    """Zero-load (tangent) ``E2D``, ``nu2D`` from the exact linear response (eqs ``uniax``, ``extforce``).

    One solve with the stress-free stiffness matrix, ``dr = K^-1 f`` for the
    forces of :func:`equitissue.scenes.uniaxial` (rigid modes removed,
    :func:`~equitissue.analysis.sensitivity.linear_response`), no load
    stepping. The strains per unit stress ``sigma = F / W_s`` are read with
    the gauges of :func:`uniaxial_moduli` (loaded stripes, middle bands: the
    limits of its secant values as ``F -> 0``) and with an affine gauge
    (:func:`affine_strain`) over the band ``region`` of the x-extent, full
    height, across which the mean axial stress is ``F / W`` by force balance.

    Parameters
    ----------
    tissue : Tissue
        Stress-free reference sample.
    fraction : float, default 0.1
        Width of the loaded stripes.
    region : (float, float), default (0.25, 0.75)
        The affine gauge's band, as fractions of the x-extent.

    Returns
    -------
    dict
        ``E2D``, ``nu2D`` (stripe gauge), ``E2D_middle``, ``nu2D_middle``
        (middle gauge), ``E2D_affine``, ``nu2D_affine`` (affine gauge),
        ``width`` (``W_s``, cell sizes). ``E2D`` in units of ``k3`` (force
        per length), ``nu2D`` dimensionless.

    Raises
    ------
    ValueError
        A stripe is empty.
    FactorizationError
        The stiffness matrix has a zero mode that is not a rigid motion.
    """
    require_tissue(tissue, "tangent_uniaxial_moduli")
    gauge = UniaxialGauge.of(tissue, fraction)
    F = scenes.force_unit(tissue)
    dr = _tangent_response(tissue, scenes.uniaxial(tissue, F, fraction))
    ref = gauge.lengths(tissue.positions)
    sigma = F / gauge.width
    strain = np.array([_gap(dr, gauge.low, gauge.high, 0), _gap(dr, gauge.bottom, gauge.top, 1),
                       _gap(dr, gauge.mid_low, gauge.mid_high, 0)]) / ref
    eps = affine_strain(dr, tissue.positions, _band(tissue, 0, *region))
    return dict(E2D=sigma / strain[0], nu2D=-strain[1] / strain[0], E2D_middle=sigma / strain[2],
                nu2D_middle=-strain[1] / strain[2], E2D_affine=sigma / eps[0, 0],
                nu2D_affine=-eps[1, 1] / eps[0, 0], width=gauge.width)


# --------------------------------------------------------------------------
# In-plane shear (Fig. 3)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class ShearGauge:
    """Particle sets for the shear measurements (module docstring).

    ``low``/``high``: the loaded stripes (along y). ``lower``/``upper``:
    full-width bands at 30-40% and 60-70% of the y-extent; ``left``/``right``:
    the outer 10% in x of the band 30-70% in y. They give the mean shear
    strain ``du_x/dy + du_y/dx`` across the middle of the sample.
    """

    low: np.ndarray
    high: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    left: np.ndarray
    right: np.ndarray
    length: float

    @classmethod
    def of(cls, tissue, fraction: float = 0.1) -> ShearGauge:
        """The gauge of the reference ``tissue`` for stripes of width ``fraction``.

        Parameters
        ----------
        tissue : Tissue
            The reference (undeformed) sample.
        fraction : float, default 0.1
            Width of the loaded stripes (:func:`equitissue.scenes.stripes`).

        Returns
        -------
        ShearGauge
        """
        low, high = scenes.stripes(tissue, "y", fraction)
        band = _band(tissue, 1, 0.3, 0.7)
        lo, hi = _extent(tissue, 0)
        return cls(low, high, _band(tissue, 1, 0.3, 0.4), _band(tissue, 1, 0.6, 0.7),
                   _band(tissue, 0, 0.0, 0.1, band), _band(tissue, 0, 0.9, 1.0, band), hi - lo)

    def shears(self, dr: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """``(gamma_stripes, gamma_middle)`` for displacements ``dr`` from ``ref`` positions.

        Parameters
        ----------
        dr : ndarray (N, 3)
            Displacements, in cell sizes (or their derivatives).
        ref : ndarray (N, 3)
            Reference positions, in cell sizes.

        Returns
        -------
        ndarray (2,)
            Dimensionless shear strains of the loaded stripes and of the middle.
        """
        H0 = _gap(ref, self.low, self.high, 1)
        stripes = _gap(dr, self.low, self.high, 0) / H0
        middle = (_gap(dr, self.lower, self.upper, 0) / _gap(ref, self.lower, self.upper, 1)
                  + _gap(dr, self.left, self.right, 1) / _gap(ref, self.left, self.right, 0))
        return np.array([stripes, middle])


def shear_modulus(tissue, forces: Sequence[float] | None = None, *, equilibria: Sequence[Equilibrium] | None = None,
                  fraction: float = 0.1, workspace: Workspace | None = None, tol: float = 1e-10,
                  sensitivities: Sequence[str] = (), **options) -> dict:
    """2D shear modulus ``G2D = 1/c`` (section "In-plane shear", Fig. 3).

    Loaded stripes ``y < 0.1 L`` (pulled in -x) and ``y > 0.9 L`` (+x),
    constrained to slide along x (:func:`equitissue.scenes.shear`). ``c`` is
    the slope of the shear strain ``dx / H0`` of the loaded stripes against
    ``tau = F / L_s`` (the paper's definition). Because the sides of the
    sample are free, the shear stress is not uniform and this apparent
    modulus includes some bending of the sample; ``G2D_middle`` instead uses
    the mean shear strain across the middle (``du_x/dy + du_y/dx`` averaged
    over the full width, :class:`ShearGauge`), whose mean stress is exactly
    ``F / L_s`` by force balance, so for an isotropic linear material it is
    the true ``G``. Parameters as :func:`uniaxial_moduli`.

    Parameters
    ----------
    tissue : Tissue
        Stress-free reference sample.
    forces : sequence of float, optional
        Total force per side at each step (model units, ``F0 = k3 d0``).
        Default ``F/F0 = 0.4, 0.8, ..., 3.2``.
    equilibria : sequence of Equilibrium, optional
        Precomputed converged equilibria at ``forces`` (else computed by
        :func:`continuation` with ``scenes.shear``).
    fraction : float, default 0.1
        Width of the loaded stripes (along y).
    workspace : Workspace, optional
        Shared solver state for the continuation.
    tol : float, default 1e-10
        Residual tolerance of each solve (force units ``F0``).
    sensitivities : sequence of {"k1", "k2", "k3"}
        Also return exact derivatives ``dG2D_dk1``, ...
    **options
        Passed to :func:`equitissue.equilibrate`.

    Returns
    -------
    dict
        ``G2D``, ``G2D_middle``, ``r2``, ``max_shear``, ``H0``, ``length``,
        ``forces``, ``shear``, ``iterations``; ``dG2D_dk1``, ... if requested.
        ``G2D`` is a force per length (units of ``k3``), lengths are in cell
        sizes, shears dimensionless.

    Raises
    ------
    ValueError
        ``forces`` are not at least two positive loads, or a stripe is empty.
    ConvergenceError
        An equilibrium of the continuation did not converge.
    """
    require_tissue(tissue, "shear_modulus")
    _check_options(options, "shear_modulus")
    f = _default_forces(tissue, forces)
    gauge = ShearGauge.of(tissue, fraction)
    if equilibria is None:
        equilibria = continuation(tissue, lambda t, F: scenes.shear(t, F, fraction), f,
                                  workspace=workspace, tol=tol, **options)
    ref = tissue.positions
    gamma = np.array([gauge.shears(eq.tissue.positions - ref, ref) for eq in equilibria])
    tau = f / gauge.length
    c, r2, wts = linear_fit(tau, gamma[:, 0])
    c_mid, r2_mid, _ = linear_fit(tau, gamma[:, 1])
    out = dict(G2D=1.0 / c, G2D_middle=1.0 / c_mid, r2=r2, r2_middle=r2_mid,
               max_shear=float(np.abs(gamma[:, 0]).max()), H0=_gap(ref, gauge.low, gauge.high, 1),
               length=gauge.length, forces=f.tolist(), shear=gamma[:, 0].tolist(),
               iterations=int(sum(eq.iterations for eq in equilibria)))
    if sensitivities:
        loads = [scenes.shear(tissue, float(F), fraction) for F in f]
        dg = sensitivity_series(equilibria, loads, sensitivities, lambda dr: gauge.shears(dr, ref)[0])
        for name in sensitivities:
            out[f"dG2D_d{name}"] = -float(wts @ dg[name]) / c**2
    return out


def tangent_shear_modulus(tissue, fraction: float = 0.1, region: tuple[float, float] = (0.3, 0.7)) -> dict:
    """Zero-load (tangent) ``G2D`` from the exact linear response (section "In-plane shear").

    One solve with the stress-free stiffness matrix for the loads of
    :func:`equitissue.scenes.shear` (rigid x-translation removed), no load
    stepping. The shear strain per unit ``tau = F / L_s`` is read with the
    gauges of :func:`shear_modulus` (``G2D``: loaded stripes; ``G2D_middle``)
    and with an affine gauge (:func:`affine_strain`, ``gamma = 2 eps_xy``)
    over the full-width band ``region`` of the y-extent, across which the
    mean shear stress is ``F / L_s`` by force balance.

    Parameters
    ----------
    tissue : Tissue
        Stress-free reference sample.
    fraction : float, default 0.1
        Width of the loaded stripes (along y).
    region : (float, float), default (0.3, 0.7)
        The affine gauge's band, as fractions of the y-extent.

    Returns
    -------
    dict
        ``G2D``, ``G2D_middle``, ``G2D_affine`` (units of ``k3``) and
        ``length`` (``L_s``, cell sizes).

    Raises
    ------
    ValueError
        A stripe is empty.
    FactorizationError
        The stiffness matrix has a zero mode that is not a rigid motion.
    """
    require_tissue(tissue, "tangent_shear_modulus")
    gauge = ShearGauge.of(tissue, fraction)
    F = scenes.force_unit(tissue)
    ref = tissue.positions
    dr = _tangent_response(tissue, scenes.shear(tissue, F, fraction))
    tau = F / gauge.length
    gamma = gauge.shears(dr, ref)
    eps = affine_strain(dr, ref, _band(tissue, 1, *region))
    return dict(G2D=tau / gamma[0], G2D_middle=tau / gamma[1], G2D_affine=tau / (2 * eps[0, 1]),
                length=gauge.length)


# --------------------------------------------------------------------------
# Plate bending (Fig. 4)
# --------------------------------------------------------------------------
def cubic_profile(s: np.ndarray, z: np.ndarray) -> dict:
    """How cubic a deflection profile ``z(s)`` is (section "Bending").

    Fits over the unloaded span: a full cubic ``c0 + c1 s + c2 s^2 + c3 s^3``
    (``r2_cubic``), a quadratic for comparison (``r2_quadratic``), and the
    clamped Euler-Bernoulli cantilever form ``z = A s^2 + B s^3`` (zero
    deflection and slope at the clamp, ``r2_clamped``); for a tip load at
    distance ``ell`` that form has ``-A / (3 B) = ell`` (``load_point``).

    Parameters
    ----------
    s : array_like (n,)
        Distance from the clamp edge, in cell sizes.
    z : array_like (n,)
        Deflection at ``s``, in cell sizes.

    Returns
    -------
    dict
        ``r2_cubic``, ``r2_quadratic``, ``r2_clamped`` (coefficients of
        determination) and ``load_point`` (cell sizes; ``inf`` if the cubic
        coefficient ``B`` is 0).
    """
    s = np.asarray(s, float)
    z = np.asarray(z, float)
    ss = float(((z - z.mean()) ** 2).sum())

    def r2(fit):
        r = z - fit
        return 1.0 - float(r @ r) / ss if ss > 0 else 1.0

    cubic = np.polyval(np.polyfit(s, z, 3), s)
    quad = np.polyval(np.polyfit(s, z, 2), s)
    M = np.column_stack([s**2, s**3])
    (A, B), *_ = np.linalg.lstsq(M, z, rcond=None)
    return dict(r2_cubic=r2(cubic), r2_quadratic=r2(quad), r2_clamped=r2(M @ [A, B]),
                load_point=float(-A / (3 * B)) if B != 0 else float("inf"))


def _stress_free_compliance(tissue, loads: Loads, high: np.ndarray) -> float:
    """Mean z of the loaded stripe per unit load from the stress-free stiffness (linear response)."""
    if dofs.is_planar(tissue, loads):
        raise ValueError("plate bending must be solved in 3D")
    dr, _ = linear_response(tissue, loads)
    return float(dr[high, 2].mean()) / float(loads.forces[:, 2].sum())


def bending_modulus(tissue, forces: Sequence[float] | None = None, *, deflection: float = 0.01,
                    fraction: float = 0.1, workspace: Workspace | None = None, rtol: float = 1e-7,
                    sensitivities: Sequence[str] = (), **options) -> dict:
    """Effective bending modulus ``EI`` from plate bending (eq ``flex``, Fig. 4).

    Left 10% clamped, +z force ``F`` shared by the rightmost 10%
    (:func:`equitissue.scenes.plate_bending`); ``z = F ell^3 / (3 EI)``.

    Parameters
    ----------
    tissue : Tissue
        Stress-free reference sheet (solved in 3D).
    forces : sequence of float, optional
        Loads. Default: small deflections, ``F = F1 (1/3, 2/3, 1)`` with
        ``F1`` giving a tip deflection ``deflection * ell`` by the linear
        response at the stress-free state. Model units (``F0 = k3 d0``).
    deflection : float, default 0.01
        Target tip deflection of the default loads, relative to the lever
        arm ``ell``.
    fraction : float, default 0.1
        Width of the clamped and the loaded stripe.
    workspace : Workspace, optional
        Shared solver state for the continuation.
    rtol : float
        Newton tolerance relative to the force per loaded particle.
    sensitivities : sequence of {"k1", "k2", "k3"}
        Also return exact derivatives ``dEI_dk1``, ...
    **options
        Passed to :func:`equitissue.equilibrate`.

    Returns
    -------
    dict
        ``EI``, ``EI_linear`` (from the stress-free stiffness, exact linear
        response), ``nonlinearity`` (relative change of ``z/F`` between the
        smallest and largest load), ``r2``, ``lever``, ``width``, ``length``,
        ``forces``, ``z``, ``max_deflection`` (relative to ``ell``), the
        profile fits of :func:`cubic_profile` at the largest load,
        ``iterations``; ``dEI_dk1``, ... if requested. ``EI`` is a force
        times a length squared (``F0 d0^2 = k3 d0^3``); lengths in cell sizes.

    Raises
    ------
    ValueError
        The scene is planar-only (plate bending must be solved in 3D), or a
        stripe is empty.
    ConvergenceError
        An equilibrium of the continuation did not converge.
    """
    require_tissue(tissue, "bending_modulus")
    _check_options(options, "bending_modulus")
    low, high = scenes.stripes(tissue, "x", fraction)
    x = tissue.positions[:, 0]
    edge = float(x[low].max())
    lever = float(x[high].mean()) - edge
    probe = scenes.plate_bending(tissue, 1.0, fraction)
    c_lin = _stress_free_compliance(tissue, probe, high)
    if forces is None:
        forces = deflection * lever / c_lin * np.array([1 / 3, 2 / 3, 1.0])
    f = np.asarray(forces, float)
    tols = np.maximum(rtol * f / len(high), 1e-13)
    eqs = continuation(tissue, lambda t, F: scenes.plate_bending(t, F, fraction), f, workspace=workspace,
                       tol=tols, **options)
    z = np.array([eq.tissue.positions[high, 2].mean() - tissue.positions[high, 2].mean() for eq in eqs])
    c, r2, wts = linear_fit(f, z)
    lo, hi = _extent(tissue, 1)
    span = np.flatnonzero((x > edge) & (x < x[high].min()))
    profile = cubic_profile(x[span] - edge, eqs[-1].tissue.positions[span, 2] - tissue.positions[span, 2])
    out = dict(EI=lever**3 / (3 * c), EI_linear=lever**3 / (3 * c_lin),
               nonlinearity=float((z[-1] / f[-1]) / (z[0] / f[0]) - 1.0), r2=r2, lever=lever, width=hi - lo,
               length=float(x.max() - x.min()), forces=f.tolist(), z=z.tolist(),
               max_deflection=float(np.abs(z).max() / lever), iterations=int(sum(eq.iterations for eq in eqs)),
               **profile)
    if sensitivities:
        loads = [scenes.plate_bending(tissue, float(F), fraction) for F in f]
        dz = sensitivity_series(eqs, loads, sensitivities, lambda dr: float(dr[high, 2].mean()))
        for name in sensitivities:
            out[f"dEI_d{name}"] = -lever**3 / (3 * c**2) * float(wts @ dz[name])
    return out


def effective_thickness(EI: float, E2D: float, width: float) -> float:
    """Thickness ``w`` of a homogeneous plate with the same ``EI`` and ``E2D``.

    ``I = W w^3 / 12`` and ``E = E2D / w`` give ``EI = E2D W w^2 / 12``, so
    ``w = sqrt(12 EI / (E2D W))``; with ``EI = F L^3 / (3 z)`` (eq ``flex``)
    and ``W = L`` this is the paper's ``w = 2 L sqrt(F / (E2D z))``.
    Units: those of ``width`` (cell sizes in model units).

    Parameters
    ----------
    EI : float
        Effective bending modulus (eq ``flex``), in ``F0 d0^2``
        (:func:`bending_modulus`).
    E2D : float
        2D Young's modulus, force per length (units of ``k3``;
        :func:`uniaxial_moduli`).
    width : float
        Sample width ``W`` across the bending direction, in cell sizes.

    Returns
    -------
    float
        The thickness ``w``, in cell sizes.
    """
    return float(np.sqrt(12.0 * EI / (E2D * width)))
