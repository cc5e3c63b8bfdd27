"""Paper-form forces, torques and energy, written by hand.

This module is the independent reference: it implements eqs ``Mbend``,
``Mtorque``, ``MA``, ``MB``, ``Fpara`` and the torque balance
``torq_balance`` directly, in the coordinate-free form
``F_A = k3 (d - ell) u - u x (M_A + M_B) / d`` (``docs/design.md``), without the
generated kernels. The RK4 reference relaxer and the tests use it.
"""

from __future__ import annotations

import numpy as np

from ..errors import require_tissue
from .geometry import cross, planar_link_vectors

__all__ = ["TWIST_RULES", "energy", "force_law", "forces", "link_energies", "link_forces", "twist_torque"]

#: Twist torque conventions: ``"energy"`` (default) ``k2 n_A x n_B``, minus the gradient of
#: ``k2 (1 - n_A.n_B)``; ``"reference"`` the authors' public code: the normals projected
#: perpendicular to the link (and normalised) before the cross product, with no energy.
TWIST_RULES = ("energy", "reference")


def _perpendicular(n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Unit part of ``n`` perpendicular to ``u`` (row-wise)."""
    p = n - np.sum(n * u, axis=1)[:, None] * u
    return p / np.linalg.norm(p, axis=1)[:, None]


def twist_torque(nA: np.ndarray, nB: np.ndarray, u: np.ndarray, k2: np.ndarray,
                 rule: str = "energy") -> np.ndarray:
    """Twist torque on end A of each link (eq ``Mtorque``); end B gets minus it.

    Parameters
    ----------
    nA, nB : ndarray (L, 3)
        Lab-frame normals of the two ends (unit).
    u : ndarray (L, 3)
        Unit link directions, A to B.
    k2 : ndarray (L, 1)
        Twist stiffness, in ``k3 d0^2``.
    rule : {"energy", "reference"}
        ``"energy"``: ``k2 n_A x n_B`` (energy consistent); ``"reference"``:
        ``k2 p_A x p_B`` with ``p`` the normals' unit parts perpendicular to
        ``u`` (the authors' code; not the gradient of any energy).

    Returns
    -------
    ndarray (L, 3)
        Torque on end A, in ``F0 d0``.

    Raises
    ------
    ValueError
        Unknown ``rule``.
    """
    if rule == "energy":
        return k2 * cross(nA, nB)
    if rule == "reference":
        return k2 * cross(_perpendicular(nA, u), _perpendicular(nB, u))
    raise ValueError(f"twist_rule must be one of {TWIST_RULES}, not {rule!r}")


def link_forces(tissue, twist_rule: str = "energy") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force on end A and torques on both ends of every link.

    Torques are eqs ``Mbend`` + ``Mtorque`` = ``MA``, ``MB``; the force is
    ``F_A = k3 (d - ell) u - u x (M_A + M_B) / d``: the axial part of eq
    ``Fpara`` plus the shear force that solves the torque balance
    ``torq_balance`` exactly (coordinate-free form of eqs ``Fperp1``,
    ``Fperp2``). The twist torques cancel in ``M_A + M_B``, so the forces do
    not depend on ``twist_rule``.

    Parameters
    ----------
    tissue : Tissue
        The current state (positions in cell sizes ``d0``, ``k1``, ``k2`` in
        ``k3 d0^2``, ``k3`` force per length).
    twist_rule : {"energy", "reference"}, default "energy"
        Twist torque convention (:func:`twist_torque`).

    Returns
    -------
    F_A : ndarray (L, 3)
        Force of link ``l`` on particle ``links[l, 0]``; the force on
        ``links[l, 1]`` is ``-F_A`` (eqs ``Fcompos``-``Fpara``). In
        ``F0 = k3 d0``.
    M_A, M_B : ndarray (L, 3)
        Torques on the two ends (eqs ``MA``, ``MB``), in ``F0 d0``.
    """
    require_tissue(tissue, "link_forces")
    _require_rule(twist_rule)
    return _link_forces(tissue, twist_rule, _exactly_planar(tissue))


def _require_rule(twist_rule: str) -> None:
    if twist_rule not in TWIST_RULES:
        raise ValueError(f"twist_rule must be one of {TWIST_RULES}, not {twist_rule!r}")


def _link_forces(tissue, twist_rule: str, planar: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`link_forces` without the checks; ``planar``: the tissue is exactly planar."""
    if planar:
        return _planar_link_forces(tissue)
    d, tA, tB, nA, nB = tissue.link_vectors()
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    k1, k2, k3 = tissue.k1[:, None], tissue.k2[:, None], tissue.k3[:, None]
    twist = twist_torque(nA, nB, u, k2, twist_rule)  # eq Mtorque
    M_A = k1 * cross(tA, u) + twist  # eq MA
    M_B = -k1 * cross(tB, u) - twist  # eq MB (u_BA = -u_AB)
    axial = k3 * (length - tissue.rest_length)[:, None] * u  # eq Fpara
    shear = -cross(u, M_A + M_B) / length[:, None]  # eq torq_balance solved for F_A
    return axial + shear, M_A, M_B


def _exactly_planar(tissue) -> bool:
    """z = 0, orientations rotations about z, ``t0`` in the plane and ``n0 = +-e_z``, all exactly.

    No tolerance: a state off the plane by any amount takes the general path.
    """
    R, t0, n0 = tissue.orientations, tissue.t0, tissue.n0
    return bool(tissue.n_links and not tissue.positions[:, 2].any() and not R[:, 2, :2].any()
                and not R[:, :2, 2].any() and (R[:, 2, 2] == 1.0).all() and not t0[:, :, 2].any()
                and not n0[:, :, :2].any() and (np.abs(n0[:, :, 2]) == 1.0).all())


def _planar_link_forces(tissue) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`link_forces` of an exactly planar tissue, in the plane.

    The normals are ``+-e_z`` at both ends, so the twist torque (eq
    ``Mtorque``, either rule) vanishes and the bending torques (eq
    ``Mbend``) are about z: ``M_A = k1 (t_A x u)_z``, ``M_B = -k1 (t_B x u)_z``;
    the force is the same ``F_A = k3 (d - ell) u - u x (M_A + M_B) / d``.
    """
    d, tA, tB = planar_link_vectors(tissue)
    length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])  # the bits of np.linalg.norm of (x, y, 0)
    u = d / length[:, None]
    mA = tissue.k1 * (tA[:, 0] * u[:, 1] - tA[:, 1] * u[:, 0])  # eq MA
    mB = -tissue.k1 * (tB[:, 0] * u[:, 1] - tB[:, 1] * u[:, 0])  # eq MB
    m = (mA + mB) / length
    stretch = tissue.k3 * (length - tissue.rest_length)  # eq Fpara
    L = len(length)
    F_A, M_A, M_B = np.zeros((L, 3)), np.zeros((L, 3)), np.zeros((L, 3))
    F_A[:, 0] = stretch * u[:, 0] - u[:, 1] * m  # eq torq_balance: -u x (0, 0, M_A + M_B) / d
    F_A[:, 1] = stretch * u[:, 1] + u[:, 0] * m
    M_A[:, 2], M_B[:, 2] = mA, mB
    return F_A, M_A, M_B


def forces(tissue, loads=None, *, constrained: bool = True,
           twist_rule: str = "energy") -> tuple[np.ndarray, np.ndarray]:
    """Net force ``F_i`` and torque ``M_i`` on every particle.

    ``F_i = F_i^ext + sum_l F_{i,l} - k0_i (r_i - r0_i)`` and
    ``M_i = M_i^ext + sum_l M_{i,l}`` (section "Mechanical equilibrium",
    eq ``fix1`` for anchors).

    Parameters
    ----------
    tissue : Tissue
        The current state (positions in cell sizes ``d0``).
    loads : Loads, optional
        External forces, torques, anchors and constraints; default none
        (link forces only, nothing projected).
    constrained : bool
        If True (default), return ``P_i F_i`` and ``Q_i M_i`` (eqs ``relaxF``,
        ``relaxM``): the components along fixed degrees of freedom are zeroed.
        At equilibrium these vanish.

    Returns
    -------
    F, M : ndarray (N, 3)
        Net force on each particle in ``F0 = k3 d0`` and net torque in
        ``F0 d0``.

    Raises
    ------
    InvalidLoadsError
        ``loads`` do not fit ``tissue``.
    """
    require_tissue(tissue, "forces")
    _require_rule(twist_rule)
    if loads is not None:
        loads.check(tissue)
    planar = _exactly_planar(tissue)
    return _net_forces(tissue, loads, _link_forces(tissue, twist_rule, planar), planar, constrained)


def force_law(loads=None, *, twist_rule: str = "energy"):
    """:func:`forces` for a sequence of states of one tissue, the checks made once.

    What RK4 evaluates four times per step (section "Numerical solution",
    eqs ``relaxF``, ``relaxM``). The returned function gives the bits of
    ``forces(state, loads, twist_rule=twist_rule)``; it skips the
    validation of ``loads`` (the caller checks them once, e.g.
    ``loads.check(tissue)``) and, where the first state is exactly planar and
    the loads keep it in the plane (:meth:`Loads.in_plane`: forces in-plane,
    torques about z, anchors in the plane), the planarity test of every later state: such a
    relaxation stays exactly planar, since every force it moves by has zero
    z, and every torque zero x and y, components. So the states passed must
    be those of one relaxation driven by these forces (as RK4's stages are),
    not arbitrary states of the tissue.

    Parameters
    ----------
    loads : Loads, optional
        External forces, torques, anchors and constraints (already checked).
    twist_rule : {"energy", "reference"}
        Twist torque convention (:func:`twist_torque`).

    Returns
    -------
    callable
        ``law(state) -> (F, M)``, constrained as :func:`forces`.

    Raises
    ------
    ValueError
        Unknown ``twist_rule``.
    """
    _require_rule(twist_rule)
    stays = None

    def law(state) -> tuple[np.ndarray, np.ndarray]:
        nonlocal stays
        planar = bool(stays) or _exactly_planar(state)
        if stays is None:
            stays = planar and (loads is None or loads.in_plane())
        return _net_forces(state, loads, _link_forces(state, twist_rule, planar), planar, True)

    return law


def _net_forces(tissue, loads, link: tuple, planar: bool, constrained: bool) -> tuple[np.ndarray, np.ndarray]:
    """Sum the link forces and torques on the particles and add the loads (:func:`forces`).

    Where the link terms are planar (``planar``), their z forces and x, y
    torques are zero and are not summed: the sums would be zero too.
    """
    n = tissue.n_particles
    a, b = tissue.links[:, 0], tissue.links[:, 1]
    F_A, M_A, M_B = link
    F = np.zeros((n, 3))
    M = np.zeros((n, 3))
    for k in ((0, 1) if planar else range(3)):
        F[:, k] = np.bincount(a, F_A[:, k], n) - np.bincount(b, F_A[:, k], n)
    for k in ((2,) if planar else range(3)):
        M[:, k] = np.bincount(a, M_A[:, k], n) + np.bincount(b, M_B[:, k], n)
    if loads is not None:
        F += loads.forces + loads.anchor_forces(tissue.positions)
        M += loads.torques
        if constrained:
            F *= loads.free_translation
            M *= loads.free_rotation
    return F, M


def link_energies(tissue) -> np.ndarray:
    """Elastic energy of every link (L,).

    ``E_l = k1 (2 - t_A.u + t_B.u) + k2 (1 - n_A.n_B) + k3/2 (d - ell)^2``.

    Its gradient is minus the forces and torques of :func:`link_forces`
    (proved in ``derivations/``): the bend, twist and stretch terms are the
    potentials of eqs ``Mbend``, ``Mtorque`` and ``Fpara``.

    Parameters
    ----------
    tissue : Tissue
        The current state.

    Returns
    -------
    ndarray (L,)
        Energy of each link, in ``F0 d0 = k3 d0^2``.
    """
    require_tissue(tissue, "link_energies")
    d, tA, tB, nA, nB = tissue.link_vectors()
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    dot = lambda x, y: np.einsum("ij,ij->i", x, y)  # noqa: E731
    bend = tissue.k1 * (2.0 - dot(tA, u) + dot(tB, u))
    twist = tissue.k2 * (1.0 - dot(nA, nB))
    stretch = 0.5 * tissue.k3 * (length - tissue.rest_length) ** 2
    return bend + twist + stretch


def energy(tissue, loads=None) -> float:
    """Total potential energy ``Pi`` (``docs/design.md``).

    The sum of the link energies (:func:`link_energies`), the anchor springs
    (eq ``fix1``) and the potential ``-sum_i F_ext_i . r_i`` of dead forces.

    Dead external torques have no global potential on SO(3) and are not
    included (the Newton line search accounts for their work along each step).

    Parameters
    ----------
    tissue : Tissue
        The current state (positions in cell sizes ``d0``).
    loads : Loads, optional
        External loads; default none (link energies only).

    Returns
    -------
    float
        ``Pi`` in ``F0 d0 = k3 d0^2``.

    Raises
    ------
    InvalidLoadsError
        ``loads`` do not fit ``tissue``.
    """
    require_tissue(tissue, "energy")
    total = float(link_energies(tissue).sum())
    if loads is not None:
        loads.check(tissue)
        total += loads.anchor_energy(tissue.positions) - float(np.sum(loads.forces * tissue.positions))
    return total
