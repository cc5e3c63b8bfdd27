"""The loading scenes of the paper's section "Results".

Each returns :class:`~equitissue.Loads`. ``force`` is the total magnitude
on each side (eq ``extforce``: ``sum_i |F_i^ext| = 2 F``), in model units;
write ``force=3.2 * force_unit(tissue)`` for the paper's ``F/F0 = 3.2``.
Stripes are the particles within ``fraction`` of the sample's extent from
its low / high edge along an axis (the paper's ``x < 0.1 L``, ``x > 0.9 L``).
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidTissueError, require_tissue
from .loads import Loads

__all__ = ["clamp", "force_unit", "plate_bending", "shear", "shear_displacement", "stretch", "stripes", "uniaxial"]

_AXIS = {"x": 0, "y": 1, "z": 2}


def force_unit(tissue) -> float:
    """The paper's force unit ``F0 = k3 d0`` (mean k3 times mean rest length).

    Parameters
    ----------
    tissue : Tissue
        The sample; its links' ``k3`` (force/length) and rest lengths (cell
        sizes) set the unit.

    Returns
    -------
    float
        ``F0 = mean(k3) * mean(rest_length)``, in the model's force units.

    Raises
    ------
    InvalidTissueError
        The tissue has no links (the unit is a mean over links).
    """
    require_tissue(tissue, "force_unit")
    if tissue.n_links == 0:
        raise InvalidTissueError("links", "force_unit: the tissue has no links; F0 = k3 d0 is a mean over links")
    return float(np.mean(tissue.k3) * np.mean(tissue.rest_length))


def stripes(tissue, axis: str = "x", fraction: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the particles in the low and high stripes along ``axis``.

    The stripes are the particles within ``fraction`` of the sample's extent
    from its low / high edge (the paper's ``x < 0.1 L``, ``x > 0.9 L`` of eq
    ``uniax``).

    Parameters
    ----------
    tissue : Tissue
        The sample (positions in cell sizes ``d0``).
    axis : {"x", "y", "z"}, default "x"
        Lab-frame axis across which the stripes are cut.
    fraction : float, default 0.1
        Stripe width as a fraction of the extent along ``axis``, in (0, 0.5).

    Returns
    -------
    low, high : ndarray of int
        Particle indices of the low and high stripes (possibly empty).

    Raises
    ------
    ValueError
        ``fraction`` is not in (0, 0.5).
    """
    require_tissue(tissue, "scenes")
    if not 0 < fraction < 0.5:
        raise ValueError(f"fraction must be in (0, 0.5), got {fraction}")
    c = tissue.positions[:, _AXIS[axis]]
    lo, hi = c.min(), c.max()
    extent = hi - lo
    low = np.flatnonzero(c < lo + fraction * extent)
    high = np.flatnonzero(c > hi - fraction * extent)
    return low, high


def _pull(tissue, low, high, force: float, direction: np.ndarray) -> Loads:
    if len(low) == 0 or len(high) == 0:
        raise ValueError("a loaded stripe is empty: sample too small for this fraction")
    loads = Loads(tissue)
    loads.add_force(low, -force / len(low) * direction)
    loads.add_force(high, force / len(high) * direction)
    return loads


def uniaxial(tissue, force: float, fraction: float = 0.1) -> Loads:
    """Uniaxial tension along x (eq ``uniax``).

    Particles with ``x < 0.1 L`` pulled in -x, ``x > 0.9 L`` in +x, each
    side's forces summing to ``force`` (eq ``extforce``), shared equally by
    the particles of the stripe. The sample floats free (no constraint).

    Parameters
    ----------
    tissue : Tissue
        The sample (positions in cell sizes ``d0``).
    force : float
        Total force magnitude per side, ``F`` of eq ``extforce``, in
        ``F0 = k3 d0`` model units (see :func:`force_unit`).
    fraction : float, default 0.1
        Width of each loaded stripe as a fraction of the x extent.

    Returns
    -------
    Loads
        The dead forces; no constraints, no anchors.

    Raises
    ------
    ValueError
        ``fraction`` is not in (0, 0.5), or a loaded stripe is empty.
    """
    low, high = stripes(tissue, "x", fraction)
    return _pull(tissue, low, high, force, np.array([1.0, 0.0, 0.0]))


def shear(tissue, force: float, fraction: float = 0.1) -> Loads:
    """In-plane shear (section "In-plane shear").

    The stripe ``y < 0.1 L`` pulled in -x, ``y > 0.9 L`` in +x, total
    ``force`` per side (the forces of eq ``uniax`` on y-stripes); the loaded
    particles are constrained to move along x ("to avoid rotation"), i.e.
    ``P_i = e_x e_x^T`` in eq ``relaxF``.

    Parameters
    ----------
    tissue : Tissue
        The sample (positions in cell sizes ``d0``).
    force : float
        Total force magnitude per side, in ``F0 = k3 d0`` model units.
    fraction : float, default 0.1
        Width of each loaded stripe as a fraction of the y extent.

    Returns
    -------
    Loads
        The dead forces plus the slide constraints of the loaded particles.

    Raises
    ------
    ValueError
        ``fraction`` is not in (0, 0.5), or a loaded stripe is empty.
    """
    low, high = stripes(tissue, "y", fraction)
    loads = _pull(tissue, low, high, force, np.array([1.0, 0.0, 0.0]))
    return loads.slide(np.concatenate([low, high]), "x")


def plate_bending(tissue, force: float, fraction: float = 0.1) -> Loads:
    """Plate bending (section "Bending", eq ``flex``).

    The particles of the left 10% immobilised (translations fixed, rotations
    locked: a clamped edge), a force ``force`` perpendicular to the sheet
    (+z) shared by the rightmost 10%. The tip deflection ``z`` then defines
    ``EI`` through ``z = F L^3 / (3 EI)`` (eq ``flex``).

    Parameters
    ----------
    tissue : Tissue
        The sheet (positions in cell sizes ``d0``).
    force : float
        Total perpendicular force ``F``, in ``F0 = k3 d0`` model units.
    fraction : float, default 0.1
        Width of the clamped and of the loaded stripe as a fraction of the x
        extent.

    Returns
    -------
    Loads
        The clamp (``P_i = Q_i = 0`` on the left stripe) and the +z forces.

    Raises
    ------
    ValueError
        ``fraction`` is not in (0, 0.5), or the loaded stripe is empty.
    """
    low, high = stripes(tissue, "x", fraction)
    if len(high) == 0:
        raise ValueError("the loaded stripe is empty")
    loads = Loads(tissue).fix(low).lock_rotation(low)
    return loads.add_force(high, np.array([0.0, 0.0, force / len(high)]))


def clamp(tissue, fraction: float = 0.1, k0: float | None = None) -> Loads:
    """Hold the left and right stripes at their current positions by stiff springs (eq ``fix1``).

    ``F_i^ext = -k0 (r_i - r_i^(0))`` with ``k0 = 10 k3`` by default.
    Applied to a stretched equilibrium it holds the stretch; the reactions
    of the result are the forces needed to do so (paper Fig. 5).

    Parameters
    ----------
    tissue : Tissue
        The sample; its current positions become the anchor points ``r^(0)``.
    fraction : float, default 0.1
        Width of each anchored stripe as a fraction of the x extent.
    k0 : float, optional
        Spring constant, force per length (units of ``k3``); default
        ``10 * mean(k3)``.

    Returns
    -------
    Loads
        Anchors on both stripes; no dead forces.

    Raises
    ------
    ValueError
        ``fraction`` is not in (0, 0.5).
    InvalidLoadsError
        ``k0`` is negative or not finite.
    """
    low, high = stripes(tissue, "x", fraction)
    k0 = 10.0 * float(np.mean(tissue.k3)) if k0 is None else float(k0)
    return Loads(tissue).anchor(np.concatenate([low, high]), k0)


def stretch(tissue, strain: float, fraction: float = 0.1, lock_rotation: bool = True) -> Loads:
    """Displacement-controlled uniaxial strain: the x-stripes held at prescribed positions.

    The stripes of eq ``uniax`` (``x < 0.1 L``, ``x > 0.9 L``) are fixed in
    x, y and z, their x coordinates scaled about the sample's centre so
    the distance between the stripes' centroids changes by ``strain``
    (``strain < 0`` compresses). The force needed is read from the result's
    ``reactions`` (sum over a stripe). Unlike dead loads, this holds a
    compressed sample: it cannot turn around, and beyond its buckling
    strain a 3D sheet (``planar=False``) is a saddle that ``stable=True``
    turns into the buckled minimum.

    Parameters
    ----------
    tissue : Tissue
        The sample; its current positions are the reference.
    strain : float
        Engineering strain between the stripes (dimensionless), > -1.
    fraction : float, default 0.1
        Stripe width as a fraction of the x extent.
    lock_rotation : bool, default True
        Also lock the stripes' particle rotations (clamped ends); False
        leaves them free (the stripes still cannot tilt as a whole).

    Returns
    -------
    Loads
        Prescribed positions (``Loads.targets``) on both stripes.

    Raises
    ------
    ValueError
        ``fraction`` not in (0, 0.5), ``strain`` not finite or <= -1, or an empty stripe.
    """
    if not (np.isfinite(strain) and strain > -1):
        raise ValueError(f"strain must be a finite number > -1, got {strain}")
    low, high = stripes(tissue, "x", fraction)
    if len(low) == 0 or len(high) == 0:
        raise ValueError("a held stripe is empty: sample too small for this fraction")
    held = np.concatenate([low, high])
    centre = 0.5 * (tissue.positions[low, 0].mean() + tissue.positions[high, 0].mean())
    target = tissue.positions[held].copy()
    target[:, 0] = centre + (1.0 + strain) * (target[:, 0] - centre)
    loads = Loads(tissue).prescribe(held, target)
    return loads.lock_rotation(held) if lock_rotation else loads


def shear_displacement(tissue, strain: float, fraction: float = 0.1, lock_rotation: bool = True) -> Loads:
    """Displacement-controlled simple shear: the low y-stripe held, the high one moved along x.

    The stripes of the paper's in-plane shear (``y < 0.1 L``, ``y > 0.9 L``)
    are fixed in x, y and z; the high stripe is displaced by ``strain * H``
    along x, ``H`` the distance between the stripes' centroids. The shear
    force is read from the result's ``reactions``.

    Parameters
    ----------
    tissue : Tissue
        The sample; its current positions are the reference.
    strain : float
        Engineering shear strain (dimensionless).
    fraction : float, default 0.1
        Stripe width as a fraction of the y extent.
    lock_rotation : bool, default True
        Also lock the stripes' particle rotations.

    Returns
    -------
    Loads
        Prescribed positions on both stripes.

    Raises
    ------
    ValueError
        ``strain`` not finite, ``fraction`` not in (0, 0.5), or an empty stripe.
    """
    if not np.isfinite(strain):
        raise ValueError(f"strain must be a finite number, got {strain}")
    low, high = stripes(tissue, "y", fraction)
    if len(low) == 0 or len(high) == 0:
        raise ValueError("a held stripe is empty: sample too small for this fraction")
    height = tissue.positions[high, 1].mean() - tissue.positions[low, 1].mean()
    target = tissue.positions[high].copy()
    target[:, 0] += strain * height
    loads = Loads(tissue).prescribe(low, tissue.positions[low]).prescribe(high, target)
    both = np.concatenate([low, high])
    return loads.lock_rotation(both) if lock_rotation else loads
