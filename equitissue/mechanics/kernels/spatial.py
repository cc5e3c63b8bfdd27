# GENERATED FILE - DO NOT EDIT BY HAND.
# Generated from derivations/ (equitissue link model); regenerate with:
#     python -m derivations
# Vectorised spatial link kernels (energy, gradient, Hessian).
# ruff: noqa: E501


"""Spatial link kernels: energy, gradient and Hessian of one link term, vectorised.

Variables: the link vector ``d = r_B - r_A`` and the spatial rotation increments
``theta_A``, ``theta_B`` (``R <- exp([theta]x) R``), derivatives at ``theta = 0``.
Gradient order: bend ``(d, theta_A, theta_B)`` (9), stretch ``d`` (3), twist
``(theta_A, theta_B)`` (6).  Forces/torques: ``F_A = g_d``, ``F_B = -g_d``,
``M_A = -g_theta_A``, ``M_B = -g_theta_B``.  See ``derivations/README.md``.
"""

import numpy as np

__all__ = [
    "stretch_e",
    "stretch_eg",
    "stretch_egh",
    "bend_e",
    "bend_eg",
    "bend_egh",
    "twist_e",
    "twist_eg",
    "twist_egh",
]

# links per block: keeps the temporaries of one block in cache
CHUNK = 2048


def stretch_e(d, ell, k3):
    """Stretch link energy.

    E = k3/2 (|d| - ell)^2 (potential of eq Fpara).

    Parameters
    ----------
    d : (L, 3) link vectors ``r_B - r_A``.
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
    d2 = d[:, 2]
    r = np.sqrt((d0*d0) + (d1*d1) + (d2*d2))
    x = r - ell
    E[:] = k3*(x*x)/2


def stretch_eg(d, ell, k3):
    """Stretch link energy and its gradient.

    E = k3/2 (|d| - ell)^2 (potential of eq Fpara).

    Parameters
    ----------
    d : (L, 3) link vectors ``r_B - r_A``.
    ell : (L,) rest lengths.
    k3 : (L,) stretch stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 3) gradient wrt (d_x, d_y, d_z).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    ell = np.broadcast_to(np.asarray(ell, dtype=np.float64), (L,))
    k3 = np.broadcast_to(np.asarray(k3, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 3))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _stretch_eg(d[b], ell[b], k3[b], E[b], g[b])
    return E, g


def _stretch_eg(d, ell, k3, E, g):
    d0 = d[:, 0]
    d1 = d[:, 1]
    d2 = d[:, 2]
    r = np.sqrt((d0*d0) + (d1*d1) + (d2*d2))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    u2 = d2*ir
    x = r - ell
    x0 = k3*x
    E[:] = k3*(x*x)/2
    g[:, 0] = x0*u0
    g[:, 1] = x0*u1
    g[:, 2] = x0*u2


def stretch_egh(d, ell, k3):
    """Stretch link energy, gradient and Hessian.

    E = k3/2 (|d| - ell)^2 (potential of eq Fpara).

    Parameters
    ----------
    d : (L, 3) link vectors ``r_B - r_A``.
    ell : (L,) rest lengths.
    k3 : (L,) stretch stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 3) gradient wrt (d_x, d_y, d_z).
    H : (L, 3, 3) Hessian wrt the same variables (symmetric).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    ell = np.broadcast_to(np.asarray(ell, dtype=np.float64), (L,))
    k3 = np.broadcast_to(np.asarray(k3, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 3))
    H = np.empty((L, 3, 3))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _stretch_egh(d[b], ell[b], k3[b], E[b], g[b], H[b])
    return E, g, H


def _stretch_egh(d, ell, k3, E, g, H):
    d0 = d[:, 0]
    d1 = d[:, 1]
    d2 = d[:, 2]
    r = np.sqrt((d0*d0) + (d1*d1) + (d2*d2))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    u2 = d2*ir
    x = r - ell
    q = k3*x*ir
    kq = k3 - q
    x0 = k3*x
    x1 = kq*u0
    E[:] = k3*(x*x)/2
    g[:, 0] = x0*u0
    g[:, 1] = x0*u1
    g[:, 2] = x0*u2
    H[:, 0, 0] = q + kq*(u0*u0)
    h = x1*u1
    H[:, 0, 1] = h
    H[:, 1, 0] = h
    h = x1*u2
    H[:, 0, 2] = h
    H[:, 2, 0] = h
    H[:, 1, 1] = q + kq*(u1*u1)
    h = kq*u1*u2
    H[:, 1, 2] = h
    H[:, 2, 1] = h
    H[:, 2, 2] = q + kq*(u2*u2)


def bend_e(d, tA, tB, k1):
    """Bend link energy.

    E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB).

    Parameters
    ----------
    d : (L, 3) link vectors ``r_B - r_A``.
    tA : (L, 3) preferred direction at A (lab frame).
    tB : (L, 3) preferred direction at B (lab frame).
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
    d2 = d[:, 2]
    tA0 = tA[:, 0]
    tA1 = tA[:, 1]
    tA2 = tA[:, 2]
    tB0 = tB[:, 0]
    tB1 = tB[:, 1]
    tB2 = tB[:, 2]
    r = np.sqrt((d0*d0) + (d1*d1) + (d2*d2))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    u2 = d2*ir
    pA = tA0*u0 + tA1*u1 + tA2*u2
    pB = tB0*u0 + tB1*u1 + tB2*u2
    s = pA - pB
    E[:] = k1*(2 - s)


def bend_eg(d, tA, tB, k1):
    """Bend link energy and its gradient.

    E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB).

    Parameters
    ----------
    d : (L, 3) link vectors ``r_B - r_A``.
    tA : (L, 3) preferred direction at A (lab frame).
    tB : (L, 3) preferred direction at B (lab frame).
    k1 : (L,) bending stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 9) gradient wrt (d_x, d_y, d_z, thA_x, thA_y, thA_z, thB_x, thB_y, thB_z).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    tA = np.asarray(tA, dtype=np.float64)
    tB = np.asarray(tB, dtype=np.float64)
    k1 = np.broadcast_to(np.asarray(k1, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 9))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _bend_eg(d[b], tA[b], tB[b], k1[b], E[b], g[b])
    return E, g


def _bend_eg(d, tA, tB, k1, E, g):
    d0 = d[:, 0]
    d1 = d[:, 1]
    d2 = d[:, 2]
    tA0 = tA[:, 0]
    tA1 = tA[:, 1]
    tA2 = tA[:, 2]
    tB0 = tB[:, 0]
    tB1 = tB[:, 1]
    tB2 = tB[:, 2]
    r = np.sqrt((d0*d0) + (d1*d1) + (d2*d2))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    u2 = d2*ir
    a0 = tA0 - tB0
    a1 = tA1 - tB1
    a2 = tA2 - tB2
    pA = tA0*u0 + tA1*u1 + tA2*u2
    pB = tB0*u0 + tB1*u1 + tB2*u2
    s = pA - pB
    w0 = a0 - s*u0
    w1 = a1 - s*u1
    w2 = a2 - s*u2
    mA0 = tA1*u2 - tA2*u1
    mA1 = tA2*u0 - tA0*u2
    mA2 = tA0*u1 - tA1*u0
    mB0 = tB1*u2 - tB2*u1
    mB1 = tB2*u0 - tB0*u2
    mB2 = tB0*u1 - tB1*u0
    c1 = k1*ir
    E[:] = k1*(2 - s)
    g[:, 0] = -c1*w0
    g[:, 1] = -c1*w1
    g[:, 2] = -c1*w2
    g[:, 3] = -k1*mA0
    g[:, 4] = -k1*mA1
    g[:, 5] = -k1*mA2
    g[:, 6] = k1*mB0
    g[:, 7] = k1*mB1
    g[:, 8] = k1*mB2


def bend_egh(d, tA, tB, k1):
    """Bend link energy, gradient and Hessian.

    E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB).

    Parameters
    ----------
    d : (L, 3) link vectors ``r_B - r_A``.
    tA : (L, 3) preferred direction at A (lab frame).
    tB : (L, 3) preferred direction at B (lab frame).
    k1 : (L,) bending stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 9) gradient wrt (d_x, d_y, d_z, thA_x, thA_y, thA_z, thB_x, thB_y, thB_z).
    H : (L, 9, 9) Hessian wrt the same variables (symmetric).
    """
    d = np.asarray(d, dtype=np.float64)
    L = d.shape[0]
    tA = np.asarray(tA, dtype=np.float64)
    tB = np.asarray(tB, dtype=np.float64)
    k1 = np.broadcast_to(np.asarray(k1, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 9))
    H = np.empty((L, 9, 9))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _bend_egh(d[b], tA[b], tB[b], k1[b], E[b], g[b], H[b])
    return E, g, H


def _bend_egh(d, tA, tB, k1, E, g, H):
    d0 = d[:, 0]
    d1 = d[:, 1]
    d2 = d[:, 2]
    tA0 = tA[:, 0]
    tA1 = tA[:, 1]
    tA2 = tA[:, 2]
    tB0 = tB[:, 0]
    tB1 = tB[:, 1]
    tB2 = tB[:, 2]
    r = np.sqrt((d0*d0) + (d1*d1) + (d2*d2))
    ir = 1.0/r
    u0 = d0*ir
    u1 = d1*ir
    u2 = d2*ir
    a0 = tA0 - tB0
    a1 = tA1 - tB1
    a2 = tA2 - tB2
    pA = tA0*u0 + tA1*u1 + tA2*u2
    pB = tB0*u0 + tB1*u1 + tB2*u2
    s = pA - pB
    w0 = a0 - s*u0
    w1 = a1 - s*u1
    w2 = a2 - s*u2
    mA0 = tA1*u2 - tA2*u1
    mA1 = tA2*u0 - tA0*u2
    mA2 = tA0*u1 - tA1*u0
    mB0 = tB1*u2 - tB2*u1
    mB1 = tB2*u0 - tB0*u2
    mB2 = tB0*u1 - tB1*u0
    c1 = k1*ir
    c2 = k1*(ir*ir)
    x0 = s*u0
    x1 = c1*u0
    x2 = c1*u1
    x3 = c1*u2
    x4 = tA0/2
    x5 = u0/2
    x6 = u2/2
    x7 = u1/2
    E[:] = k1*(2 - s)
    g[:, 0] = -c1*w0
    g[:, 1] = -c1*w1
    g[:, 2] = -c1*w2
    g[:, 3] = -k1*mA0
    g[:, 4] = -k1*mA1
    g[:, 5] = -k1*mA2
    g[:, 6] = k1*mB0
    g[:, 7] = k1*mB1
    g[:, 8] = k1*mB2
    H[:, 3, 6] = 0.0
    H[:, 6, 3] = 0.0
    H[:, 3, 7] = 0.0
    H[:, 7, 3] = 0.0
    H[:, 3, 8] = 0.0
    H[:, 8, 3] = 0.0
    H[:, 4, 6] = 0.0
    H[:, 6, 4] = 0.0
    H[:, 4, 7] = 0.0
    H[:, 7, 4] = 0.0
    H[:, 4, 8] = 0.0
    H[:, 8, 4] = 0.0
    H[:, 5, 6] = 0.0
    H[:, 6, 5] = 0.0
    H[:, 5, 7] = 0.0
    H[:, 7, 5] = 0.0
    H[:, 5, 8] = 0.0
    H[:, 8, 5] = 0.0
    H[:, 0, 0] = c2*(s*(1 - (u0*u0)) + 2*u0*w0)
    h = c2*(u0*w1 + u1*w0 - x0*u1)
    H[:, 0, 1] = h
    H[:, 1, 0] = h
    h = c2*(u0*w2 + u2*w0 - x0*u2)
    H[:, 0, 2] = h
    H[:, 2, 0] = h
    h = x1*mA0
    H[:, 0, 3] = h
    H[:, 3, 0] = h
    h = c1*(-tA2 + mA1*u0)
    H[:, 0, 4] = h
    H[:, 4, 0] = h
    h = c1*(tA1 + mA2*u0)
    H[:, 0, 5] = h
    H[:, 5, 0] = h
    h = -x1*mB0
    H[:, 0, 6] = h
    H[:, 6, 0] = h
    h = -c1*(-tB2 + mB1*u0)
    H[:, 0, 7] = h
    H[:, 7, 0] = h
    h = -c1*(tB1 + mB2*u0)
    H[:, 0, 8] = h
    H[:, 8, 0] = h
    H[:, 1, 1] = c2*(s*(1 - (u1*u1)) + 2*u1*w1)
    h = c2*(u1*w2 + u2*w1 - s*u1*u2)
    H[:, 1, 2] = h
    H[:, 2, 1] = h
    h = c1*(tA2 + mA0*u1)
    H[:, 1, 3] = h
    H[:, 3, 1] = h
    h = x2*mA1
    H[:, 1, 4] = h
    H[:, 4, 1] = h
    h = c1*(-tA0 + mA2*u1)
    H[:, 1, 5] = h
    H[:, 5, 1] = h
    h = -c1*(tB2 + mB0*u1)
    H[:, 1, 6] = h
    H[:, 6, 1] = h
    h = -x2*mB1
    H[:, 1, 7] = h
    H[:, 7, 1] = h
    h = -c1*(-tB0 + mB2*u1)
    H[:, 1, 8] = h
    H[:, 8, 1] = h
    H[:, 2, 2] = c2*(s*(1 - (u2*u2)) + 2*u2*w2)
    h = c1*(-tA1 + mA0*u2)
    H[:, 2, 3] = h
    H[:, 3, 2] = h
    h = c1*(tA0 + mA1*u2)
    H[:, 2, 4] = h
    H[:, 4, 2] = h
    h = x3*mA2
    H[:, 2, 5] = h
    H[:, 5, 2] = h
    h = -c1*(-tB1 + mB0*u2)
    H[:, 2, 6] = h
    H[:, 6, 2] = h
    h = -c1*(tB0 + mB1*u2)
    H[:, 2, 7] = h
    H[:, 7, 2] = h
    h = -x3*mB2
    H[:, 2, 8] = h
    H[:, 8, 2] = h
    H[:, 3, 3] = -k1*(-pA + tA0*u0)
    h = -k1*(x4*u1 + x5*tA1)
    H[:, 3, 4] = h
    H[:, 4, 3] = h
    h = -k1*(x4*u2 + x5*tA2)
    H[:, 3, 5] = h
    H[:, 5, 3] = h
    H[:, 4, 4] = -k1*(-pA + tA1*u1)
    h = -k1*(x6*tA1 + x7*tA2)
    H[:, 4, 5] = h
    H[:, 5, 4] = h
    H[:, 5, 5] = -k1*(-pA + tA2*u2)
    H[:, 6, 6] = k1*(-pB + tB0*u0)
    h = k1*(x5*tB1 + x7*tB0)
    H[:, 6, 7] = h
    H[:, 7, 6] = h
    h = k1*(x5*tB2 + x6*tB0)
    H[:, 6, 8] = h
    H[:, 8, 6] = h
    H[:, 7, 7] = k1*(-pB + tB1*u1)
    h = k1*(x6*tB1 + x7*tB2)
    H[:, 7, 8] = h
    H[:, 8, 7] = h
    H[:, 8, 8] = k1*(-pB + tB2*u2)


def twist_e(nA, nB, k2):
    """Twist link energy.

    E = k2 (1 - n_A.n_B) (potential of eq Mtorque).

    Parameters
    ----------
    nA : (L, 3) normal at A (lab frame).
    nB : (L, 3) normal at B (lab frame).
    k2 : (L,) twist stiffness.

    Returns
    -------
    E : (L,) energies.
    """
    nA = np.asarray(nA, dtype=np.float64)
    L = nA.shape[0]
    nB = np.asarray(nB, dtype=np.float64)
    k2 = np.broadcast_to(np.asarray(k2, dtype=np.float64), (L,))
    E = np.empty((L,))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _twist_e(nA[b], nB[b], k2[b], E[b])
    return E


def _twist_e(nA, nB, k2, E):
    nA0 = nA[:, 0]
    nA1 = nA[:, 1]
    nA2 = nA[:, 2]
    nB0 = nB[:, 0]
    nB1 = nB[:, 1]
    nB2 = nB[:, 2]
    c = nA0*nB0 + nA1*nB1 + nA2*nB2
    E[:] = k2*(1 - c)


def twist_eg(nA, nB, k2):
    """Twist link energy and its gradient.

    E = k2 (1 - n_A.n_B) (potential of eq Mtorque).

    Parameters
    ----------
    nA : (L, 3) normal at A (lab frame).
    nB : (L, 3) normal at B (lab frame).
    k2 : (L,) twist stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 6) gradient wrt (thA_x, thA_y, thA_z, thB_x, thB_y, thB_z).
    """
    nA = np.asarray(nA, dtype=np.float64)
    L = nA.shape[0]
    nB = np.asarray(nB, dtype=np.float64)
    k2 = np.broadcast_to(np.asarray(k2, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 6))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _twist_eg(nA[b], nB[b], k2[b], E[b], g[b])
    return E, g


def _twist_eg(nA, nB, k2, E, g):
    nA0 = nA[:, 0]
    nA1 = nA[:, 1]
    nA2 = nA[:, 2]
    nB0 = nB[:, 0]
    nB1 = nB[:, 1]
    nB2 = nB[:, 2]
    c = nA0*nB0 + nA1*nB1 + nA2*nB2
    m0 = nA1*nB2 - nA2*nB1
    m1 = nA2*nB0 - nA0*nB2
    m2 = nA0*nB1 - nA1*nB0
    x0 = k2*m0
    x1 = k2*m1
    x2 = k2*m2
    E[:] = k2*(1 - c)
    g[:, 0] = -x0
    g[:, 1] = -x1
    g[:, 2] = -x2
    g[:, 3] = x0
    g[:, 4] = x1
    g[:, 5] = x2


def twist_egh(nA, nB, k2):
    """Twist link energy, gradient and Hessian.

    E = k2 (1 - n_A.n_B) (potential of eq Mtorque).

    Parameters
    ----------
    nA : (L, 3) normal at A (lab frame).
    nB : (L, 3) normal at B (lab frame).
    k2 : (L,) twist stiffness.

    Returns
    -------
    E : (L,) energies.
    g : (L, 6) gradient wrt (thA_x, thA_y, thA_z, thB_x, thB_y, thB_z).
    H : (L, 6, 6) Hessian wrt the same variables (symmetric).
    """
    nA = np.asarray(nA, dtype=np.float64)
    L = nA.shape[0]
    nB = np.asarray(nB, dtype=np.float64)
    k2 = np.broadcast_to(np.asarray(k2, dtype=np.float64), (L,))
    E = np.empty((L,))
    g = np.empty((L, 6))
    H = np.empty((L, 6, 6))
    for lo in range(0, L, CHUNK):
        b = slice(lo, lo + CHUNK)
        _twist_egh(nA[b], nB[b], k2[b], E[b], g[b], H[b])
    return E, g, H


def _twist_egh(nA, nB, k2, E, g, H):
    nA0 = nA[:, 0]
    nA1 = nA[:, 1]
    nA2 = nA[:, 2]
    nB0 = nB[:, 0]
    nB1 = nB[:, 1]
    nB2 = nB[:, 2]
    c = nA0*nB0 + nA1*nB1 + nA2*nB2
    m0 = nA1*nB2 - nA2*nB1
    m1 = nA2*nB0 - nA0*nB2
    m2 = nA0*nB1 - nA1*nB0
    x0 = k2*m0
    x1 = k2*m1
    x2 = k2*m2
    x3 = c - nA0*nB0
    x4 = x3*k2
    x5 = nA0/2
    x6 = nB0/2
    x7 = -k2*(x5*nB1 + x6*nA1)
    x8 = -k2*(x5*nB2 + x6*nA2)
    x9 = k2*nB0
    x10 = c - nA1*nB1
    x11 = x10*k2
    x12 = nA1*nB2
    x13 = nA2*nB1
    x14 = -k2*(x12/2 + x13/2)
    x15 = k2*nA0
    x16 = c - nA2*nB2
    x17 = x16*k2
    E[:] = k2*(1 - c)
    g[:, 0] = -x0
    g[:, 1] = -x1
    g[:, 2] = -x2
    g[:, 3] = x0
    g[:, 4] = x1
    g[:, 5] = x2
    H[:, 0, 0] = x4
    H[:, 0, 1] = x7
    H[:, 1, 0] = x7
    H[:, 0, 2] = x8
    H[:, 2, 0] = x8
    h = -x3*k2
    H[:, 0, 3] = h
    H[:, 3, 0] = h
    h = x9*nA1
    H[:, 0, 4] = h
    H[:, 4, 0] = h
    h = x9*nA2
    H[:, 0, 5] = h
    H[:, 5, 0] = h
    H[:, 1, 1] = x11
    H[:, 1, 2] = x14
    H[:, 2, 1] = x14
    h = x15*nB1
    H[:, 1, 3] = h
    H[:, 3, 1] = h
    h = -x10*k2
    H[:, 1, 4] = h
    H[:, 4, 1] = h
    h = x13*k2
    H[:, 1, 5] = h
    H[:, 5, 1] = h
    H[:, 2, 2] = x17
    h = x15*nB2
    H[:, 2, 3] = h
    H[:, 3, 2] = h
    h = x12*k2
    H[:, 2, 4] = h
    H[:, 4, 2] = h
    h = -x16*k2
    H[:, 2, 5] = h
    H[:, 5, 2] = h
    H[:, 3, 3] = x4
    H[:, 3, 4] = x7
    H[:, 4, 3] = x7
    H[:, 3, 5] = x8
    H[:, 5, 3] = x8
    H[:, 4, 4] = x11
    H[:, 4, 5] = x14
    H[:, 5, 4] = x14
    H[:, 5, 5] = x17
