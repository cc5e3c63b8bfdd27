# GENERATED FILE - DO NOT EDIT BY HAND.
# Generated from derivations/ (equitissue link model); regenerate with:
#     python -m derivations
# Vectorised planar link kernels (energy, gradient, Hessian).
# ruff: noqa: E501


"""Planar link kernels (z = 0, in-plane t, rotations about e_z), vectorised.

Variables: ``(d_x, d_y, theta_A, theta_B)`` for bend, ``(d_x, d_y)`` for stretch, with
``theta`` the rotation angle about ``e_z``.  Twist drops out for ``n = +-e_z``.  These
equal the spatial kernels restricted to rows/columns ``(0, 1, 5, 8)`` of bend.  See
``derivations/README.md``.
"""

import numpy as np

__all__ = [
    "stretch_e",
    "stretch_eg",
    "stretch_egh",
    "bend_e",
    "bend_eg",
    "bend_egh",
]

# links per block: keeps the temporaries of one block in cache
CHUNK = 2048


def stretch_e(d, ell, k3):
    """Stretch link energy.

    E = k3/2 (|d| - ell)^2 (potential of eq Fpara).

    Parameters
    ----------
    d : (L, 2) link vectors ``r_B - r_A`` in the plane.
    ell : (L,) rest lengths.
    k3 : (L,) stretch stiffness.

    Returns
    -------
    E : (L,) energies.
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    ell = np.broadcast_to(np.asarray(ell, dtype=np.float64), (L,))
    k3 = np.broadcast_to(np.asarray(k3, dtype=np.float64), (L,))
    E = np.empty((L,))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _stretch_e(d[b], ell[b], k3[b], E[b])
    return E


def _stretch_e(d, ell, k3, E):
    d0 = d[:, 0]
    d1 = d[:, 1]
    r = np.sqrt((d0*d0) + (d1*d1))
    x = r - ell
    E[:] = k3*(x*x)/2


def stretch_eg(d, ell, k3):
    """Stretch link energy and its gradient.

    E = k3/2 (|d| - ell)^2 (potential of eq Fpara).

    Parameters
    ----------
    d : (L, 2) link vectors ``r_B - r_A`` in the plane.
    ell : (L,) rest lengths.
    k3 : (L,) stretch stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 2) gradient wrt (d_x, d_y).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    ell = np.broadcast_to(np.asarray(ell, dtype=np.float64), (L,))
    k3 = np.broadcast_to(np.asarray(k3, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 2))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _stretch_eg(d[b], ell[b], k3[b], E[b], g[b])
    return E, g


def _stretch_eg(d, ell, k3, E, g):
    d0 = d[:, 0]
    d1 = d[:, 1]
    r = np.sqrt((d0*d0) + (d1*d1))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    x = r - ell
    x0 = k3*x
    E[:] = k3*(x*x)/2
    g[:, 0] = x0*u0
    g[:, 1] = x0*u1


def stretch_egh(d, ell, k3):
    """Stretch link energy, gradient and Hessian.

    E = k3/2 (|d| - ell)^2 (potential of eq Fpara).

    Parameters
    ----------
    d : (L, 2) link vectors ``r_B - r_A`` in the plane.
    ell : (L,) rest lengths.
    k3 : (L,) stretch stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 2) gradient wrt (d_x, d_y).
    H : (L, 2, 2) Hessian wrt the same variables (symmetric).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    ell = np.broadcast_to(np.asarray(ell, dtype=np.float64), (L,))
    k3 = np.broadcast_to(np.asarray(k3, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 2))
    H = np.empty((L, 2, 2))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _stretch_egh(d[b], ell[b], k3[b], E[b], g[b], H[b])
    return E, g, H


def _stretch_egh(d, ell, k3, E, g, H):
    d0 = d[:, 0]
    d1 = d[:, 1]
    r = np.sqrt((d0*d0) + (d1*d1))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    x = r - ell
    q = k3*x*ir
    kq = k3 - q
    x0 = k3*x
    E[:] = k3*(x*x)/2
    g[:, 0] = x0*u0
    g[:, 1] = x0*u1
    H[:, 0, 0] = q + kq*(u0*u0)
    h = kq*u0*u1
    H[:, 0, 1] = h
    H[:, 1, 0] = h
    H[:, 1, 1] = q + kq*(u1*u1)


def bend_e(d, tA, tB, k1):
    """Bend link energy.

    E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB).

    Parameters
    ----------
    d : (L, 2) link vectors ``r_B - r_A`` in the plane.
    tA : (L, 2) in-plane preferred direction at A.
    tB : (L, 2) in-plane preferred direction at B.
    k1 : (L,) bending stiffness.

    Returns
    -------
    E : (L,) energies.
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    tA = np.asarray(tA, dtype=np.float64)
    tB = np.asarray(tB, dtype=np.float64)
    k1 = np.broadcast_to(np.asarray(k1, dtype=np.float64), (L,))
    E = np.empty((L,))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _bend_e(d[b], tA[b], tB[b], k1[b], E[b])
    return E


def _bend_e(d, tA, tB, k1, E):
    d0 = d[:, 0]
    d1 = d[:, 1]
    tA0 = tA[:, 0]
    tA1 = tA[:, 1]
    tB0 = tB[:, 0]
    tB1 = tB[:, 1]
    r = np.sqrt((d0*d0) + (d1*d1))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    pA = tA0*u0 + tA1*u1
    pB = tB0*u0 + tB1*u1
    s = pA - pB
    E[:] = k1*(2 - s)


def bend_eg(d, tA, tB, k1):
    """Bend link energy and its gradient.

    E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB).

    Parameters
    ----------
    d : (L, 2) link vectors ``r_B - r_A`` in the plane.
    tA : (L, 2) in-plane preferred direction at A.
    tB : (L, 2) in-plane preferred direction at B.
    k1 : (L,) bending stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 4) gradient wrt (d_x, d_y, thA, thB).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    tA = np.asarray(tA, dtype=np.float64)
    tB = np.asarray(tB, dtype=np.float64)
    k1 = np.broadcast_to(np.asarray(k1, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 4))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _bend_eg(d[b], tA[b], tB[b], k1[b], E[b], g[b])
    return E, g


def _bend_eg(d, tA, tB, k1, E, g):
    d0 = d[:, 0]
    d1 = d[:, 1]
    tA0 = tA[:, 0]
    tA1 = tA[:, 1]
    tB0 = tB[:, 0]
    tB1 = tB[:, 1]
    r = np.sqrt((d0*d0) + (d1*d1))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    a0 = tA0 - tB0
    a1 = tA1 - tB1
    pA = tA0*u0 + tA1*u1
    pB = tB0*u0 + tB1*u1
    s = pA - pB
    w0 = a0 - s*u0
    w1 = a1 - s*u1
    mA = tA0*u1 - tA1*u0
    mB = tB0*u1 - tB1*u0
    c1 = k1*ir
    E[:] = k1*(2 - s)
    g[:, 0] = -c1*w0
    g[:, 1] = -c1*w1
    g[:, 2] = -k1*mA
    g[:, 3] = k1*mB


def bend_egh(d, tA, tB, k1):
    """Bend link energy, gradient and Hessian.

    E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB).

    Parameters
    ----------
    d : (L, 2) link vectors ``r_B - r_A`` in the plane.
    tA : (L, 2) in-plane preferred direction at A.
    tB : (L, 2) in-plane preferred direction at B.
    k1 : (L,) bending stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 4) gradient wrt (d_x, d_y, thA, thB).
    H : (L, 4, 4) Hessian wrt the same variables (symmetric).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    tA = np.asarray(tA, dtype=np.float64)
    tB = np.asarray(tB, dtype=np.float64)
    k1 = np.broadcast_to(np.asarray(k1, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 4))
    H = np.empty((L, 4, 4))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _bend_egh(d[b], tA[b], tB[b], k1[b], E[b], g[b], H[b])
    return E, g, H


def _bend_egh(d, tA, tB, k1, E, g, H):
    d0 = d[:, 0]
    d1 = d[:, 1]
    tA0 = tA[:, 0]
    tA1 = tA[:, 1]
    tB0 = tB[:, 0]
    tB1 = tB[:, 1]
    r = np.sqrt((d0*d0) + (d1*d1))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    a0 = tA0 - tB0
    a1 = tA1 - tB1
    pA = tA0*u0 + tA1*u1
    pB = tB0*u0 + tB1*u1
    s = pA - pB
    w0 = a0 - s*u0
    w1 = a1 - s*u1
    mA = tA0*u1 - tA1*u0
    mB = tB0*u1 - tB1*u0
    c1 = k1*ir
    c2 = k1*(ir*ir)
    E[:] = k1*(2 - s)
    g[:, 0] = -c1*w0
    g[:, 1] = -c1*w1
    g[:, 2] = -k1*mA
    g[:, 3] = k1*mB
    H[:, 2, 3] = 0.0
    H[:, 3, 2] = 0.0
    H[:, 0, 0] = c2*(s*(1 - (u0*u0)) + 2*u0*w0)
    h = c2*(u0*w1 + u1*w0 - s*u0*u1)
    H[:, 0, 1] = h
    H[:, 1, 0] = h
    h = -c1*(-tA1 - mA*u0)
    H[:, 0, 2] = h
    H[:, 2, 0] = h
    h = c1*(-tB1 - mB*u0)
    H[:, 0, 3] = h
    H[:, 3, 0] = h
    H[:, 1, 1] = c2*(s*(1 - (u1*u1)) + 2*u1*w1)
    h = -c1*(tA0 - mA*u1)
    H[:, 1, 2] = h
    H[:, 2, 1] = h
    h = c1*(tB0 - mB*u1)
    H[:, 1, 3] = h
    H[:, 3, 1] = h
    H[:, 2, 2] = k1*pA
    H[:, 3, 3] = -k1*pB
