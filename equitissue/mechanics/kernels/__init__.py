# GENERATED FILE - DO NOT EDIT BY HAND.
# Generated from derivations/ (equitissue link model); regenerate with:
#     python -m derivations
# Kernel package: conventions.
# ruff: noqa: E501

"""Generated numpy kernels of the link energy (bend, twist, stretch).

Every function takes per-link arrays (L links, float64) and returns freshly
allocated float64 arrays: ``*_e`` -> ``E`` (L,); ``*_eg`` -> ``(E, g)``;
``*_egh`` -> ``(E, g, H)`` with ``g`` (L, n) and ``H`` (L, n, n) symmetric.

Conventions (lab frame): ``d = r_B - r_A``, ``u = d/|d|``; rotations are spatial
increments ``R <- exp([theta]x) R`` and derivatives are taken at ``theta = 0`` (true
Hessians: the second-order term of the exponential map is included).

* ``spatial.stretch_*(d, ell, k3)``: E = k3/2 (|d| - ell)^2, variables d (3).
* ``spatial.bend_*(d, tA, tB, k1)``: E = k1 (2 - tA.u + tB.u), variables
  (d, theta_A, theta_B) (9).
* ``spatial.twist_*(nA, nB, k2)``: E = k2 (1 - nA.nB), variables
  (theta_A, theta_B) (6).
* ``planar.stretch_*(d, ell, k3)``, ``planar.bend_*(d, tA, tB, k1)``: 2-vectors,
  variables (d_x, d_y) and (d_x, d_y, theta_A, theta_B), theta about e_z.

Gradients are dE/d(variables): forces and torques are F_A = g_d = -F_B,
M_A = -g_theta_A, M_B = -g_theta_B (paper eqs MA, MB, Fpara, torq_balance).
With x = (r_A, theta_A, r_B, theta_B) the 12-vector gradient and 12x12 Hessian
are T^T g and T^T H T, T = [[-I, 0, I, 0], [0, I, 0, 0], [0, 0, 0, I]].
Derivations, proofs and formulas: ``derivations/README.md``.
"""

from . import planar, spatial

__all__ = ["planar", "spatial"]
