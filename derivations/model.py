"""Symbolic model of one link: energies, and the kernel (E, g, H) expressions.

Two representations are used.

* The *Cartesian* form (functions ``cartesian_*``): the particle positions ``r_A``,
  ``r_B`` (or the link vector ``d``) are free symbols, ``|d| = sqrt(d.d)``, and a
  rotation ``theta`` acts on a body-fixed vector through the exponential map to second
  order, ``v(theta) = v + theta x v + 1/2 theta x (theta x v)``.  Gradients and
  Hessians of this form are taken by plain sympy differentiation at ``theta = 0``:
  they are the reference.

* The *kernel* form (class :class:`Kernel`): closed-form vector expressions in the
  unit vector ``u = d/|d|``, the length ``r = |d|`` and ``ir = 1/|d|`` (treated as
  independent symbols, computed once per link in the generated code).  These are the
  formulas of the derivation document and the generated numpy code is printed from
  them.  :mod:`derivations.proofs` proves that they equal the Cartesian derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

# --------------------------------------------------------------------------- #
# small vector helpers (vectors are sympy column Matrices)
# --------------------------------------------------------------------------- #


def vec(name: str, n: int = 3) -> sp.Matrix:
    """Column vector of real component symbols ``name0, name1, ...``."""
    return sp.Matrix([sp.Symbol(f"{name}{i}", real=True) for i in range(n)])


def dot(a: sp.Matrix, b: sp.Matrix) -> sp.Expr:
    return sum((a[i] * b[i] for i in range(len(a))), sp.Integer(0))


def cross(a: sp.Matrix, b: sp.Matrix) -> sp.Matrix:
    return a.cross(b)


def skew(a: sp.Matrix) -> sp.Matrix:
    """``[a]x``, the matrix with ``[a]x b = a x b``."""
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def rotate2(theta: sp.Matrix, v: sp.Matrix) -> sp.Matrix:
    """Exponential map to second order: ``v + th x v + 1/2 th x (th x v)``.

    Exact for the value, gradient and Hessian at ``theta = 0`` of
    ``theta -> f(exp([theta]x) v)`` (proof ``expmap``).
    """
    tv = cross(theta, v)
    return v + tv + cross(theta, tv) / 2


def rotate_planar(phi: sp.Symbol, v: sp.Matrix) -> sp.Matrix:
    """Exact rotation of a planar 2-vector by the angle ``phi`` about ``e_z``."""
    c, s = sp.cos(phi), sp.sin(phi)
    return sp.Matrix([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def perp2(v: sp.Matrix) -> sp.Matrix:
    """``e_z x v`` for a planar vector: ``(-v_y, v_x)`` (= d v(phi)/d phi at 0)."""
    return sp.Matrix([-v[1], v[0]])


def cross2(a: sp.Matrix, b: sp.Matrix) -> sp.Expr:
    """z component of ``a x b`` for planar vectors."""
    return a[0] * b[1] - a[1] * b[0]


# --------------------------------------------------------------------------- #
# symbols
# --------------------------------------------------------------------------- #

# per-link length symbols of the kernel form
R = sp.Symbol("r", positive=True)  # |d|
IR = sp.Symbol("ir", positive=True)  # 1/|d|
U3 = vec("u")
U2 = vec("u", 2)

# per-link inputs
D3, D2 = vec("d"), vec("d", 2)
TA, TB = vec("tA"), vec("tB")
NA, NB = vec("nA"), vec("nB")
TA2, TB2 = vec("tA", 2), vec("tB", 2)
K1, K2, K3 = sp.symbols("k1 k2 k3", real=True)
ELL = sp.Symbol("ell", real=True)

# rotation variables of the Cartesian form (differentiated, then set to zero)
THA, THB = vec("thA"), vec("thB")
PHA, PHB = sp.symbols("phA phB", real=True)  # planar angles about e_z

# particle positions (Cartesian form)
RA, RB = vec("rA"), vec("rB")


# --------------------------------------------------------------------------- #
# energies
# --------------------------------------------------------------------------- #


def stretch_energy(length, ell=ELL, k3=K3):
    """``E_stretch = k3/2 (|d| - ell)^2`` (the potential of eq Fpara)."""
    return k3 * (length - ell) ** 2 / 2


def bend_energy(u, tA, tB, k1=K1):
    """``E_bend = k1 (2 - t_A.u + t_B.u)`` (the potential of eqs Mbend, MA, MB)."""
    return k1 * (2 - dot(tA, u) + dot(tB, u))


def twist_energy(nA, nB, k2=K2):
    """``E_twist = k2 (1 - n_A.n_B)`` (the potential of eq Mtorque)."""
    return k2 * (1 - dot(nA, nB))


def cartesian_spatial_energy(d: sp.Matrix):
    """Link energy as a function of the link vector ``d`` and of ``thA``, ``thB``.

    Returns ``(E_stretch, E_bend, E_twist)``.
    """
    length = sp.sqrt(dot(d, d))
    u = d / length
    tA, tB = rotate2(THA, TA), rotate2(THB, TB)
    nA, nB = rotate2(THA, NA), rotate2(THB, NB)
    return stretch_energy(length), bend_energy(u, tA, tB), twist_energy(nA, nB)


def cartesian_planar_energy(d: sp.Matrix):
    """Planar link energy in ``(d_x, d_y, phA, phB)``, exact rotations about e_z."""
    length = sp.sqrt(dot(d, d))
    u = d / length
    tA, tB = rotate_planar(PHA, TA2), rotate_planar(PHB, TB2)
    return stretch_energy(length), bend_energy(u, tA, tB)


def paper_torques_forces(rA, rB, tA, tB, nA, nB):
    """Paper-form torques and forces, coordinate-free (eqs MA, MB, Fpara, torq_balance).

    ``M_A = k1 t_A x u + k2 n_A x n_B``, ``M_B = -k1 t_B x u + k2 n_B x n_A``,
    ``F_A = k3 (|d| - ell) u - u x (M_A + M_B)/|d|``, ``F_B = -F_A``.
    """
    d = rB - rA
    length = sp.sqrt(dot(d, d))
    u = d / length
    MA = K1 * cross(tA, u) + K2 * cross(nA, nB)
    MB = -K1 * cross(tB, u) + K2 * cross(nB, nA)
    FA = K3 * (length - ELL) * u - cross(u, MA + MB) / length
    return MA, MB, FA, -FA


# --------------------------------------------------------------------------- #
# kernel form
# --------------------------------------------------------------------------- #


@dataclass
class Kernel:
    """Energy, gradient and Hessian of one link term in kernel form.

    ``defs`` are named intermediate quantities (symbol, expression) in dependency
    order; ``E``, ``g``, ``H`` may use them and the length symbols ``u``, ``r``,
    ``ir``.  ``H`` is given as its upper triangle (``H[i][j]`` for ``j >= i``) and is
    symmetric by construction (the lower triangle is the mirror).
    """

    name: str
    space: str  # "spatial" or "planar"
    variables: list[str]
    inputs: list[tuple[str, tuple]]  # (argument name, component symbols)
    defs: list[tuple[sp.Symbol, sp.Expr]]
    E: sp.Expr
    g: list[sp.Expr]
    H_upper: dict[tuple[int, int], sp.Expr] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.g)

    def H(self) -> sp.Matrix:
        """Full symmetric Hessian (in terms of the defs)."""
        m = sp.zeros(self.n, self.n)
        for (i, j), e in self.H_upper.items():
            m[i, j] = e
            m[j, i] = e
        return m

    def expand_defs(self, expr):
        """Substitute the defs (last first) to get ``expr`` in inputs and u, r, ir."""
        for sym, val in reversed(self.defs):
            expr = expr.xreplace({sym: val}) if hasattr(expr, "xreplace") else expr
        return expr

    def full(self):
        """``(E, g, H)`` with the defs substituted."""
        E = self.expand_defs(self.E)
        g = sp.Matrix([self.expand_defs(x) for x in self.g])
        H = self.H().applyfunc(self.expand_defs)
        return E, g, H


def _upper(M: sp.Matrix) -> dict[tuple[int, int], sp.Expr]:
    return {(i, j): M[i, j] for i in range(M.rows) for j in range(i, M.cols)}


def spatial_stretch() -> Kernel:
    """``E = k3/2 x^2`` with ``x = r - ell``; ``g = k3 x u``;
    ``H = k3 (u u^T + x/r (I - u u^T)) = q I + (k3 - q) u u^T``, ``q = k3 x / r``."""
    u = U3
    x, q, kq = sp.symbols("x q kq", real=True)
    defs = [(x, R - ELL), (q, K3 * x * IR), (kq, K3 - q)]
    E = K3 * x * x / 2
    g = list(K3 * x * u)
    H = q * sp.eye(3) + kq * u * u.T
    return Kernel(
        "stretch", "spatial", ["d_x", "d_y", "d_z"],
        [("d", tuple(D3)), ("ell", (ELL,)), ("k3", (K3,))],
        defs, E, g, _upper(H),
    )


def spatial_bend() -> Kernel:
    """Bend kernel; see the derivation document for the block formulas."""
    u = U3
    a = vec("a")
    w = vec("w")
    mA, mB = vec("mA"), vec("mB")
    pA, pB, s, c1, c2 = sp.symbols("pA pB s c1 c2", real=True)
    defs = (
        [(a[i], TA[i] - TB[i]) for i in range(3)]
        + [(pA, dot(TA, u)), (pB, dot(TB, u)), (s, pA - pB)]
        + [(w[i], a[i] - s * u[i]) for i in range(3)]
        + [(mA[i], cross(TA, u)[i]) for i in range(3)]
        + [(mB[i], cross(TB, u)[i]) for i in range(3)]
        + [(c1, K1 * IR), (c2, K1 * IR * IR)]
    )
    I3 = sp.eye(3)
    E = K1 * (2 - s)
    g = list(-c1 * w) + list(-K1 * mA) + list(K1 * mB)
    P = I3 - u * u.T
    Hdd = c2 * (s * P + u * w.T + w * u.T)
    HdA = c1 * (skew(TA) + u * mA.T)  # = k1/r (I - u u^T) [t_A]x
    HdB = -c1 * (skew(TB) + u * mB.T)  # = -k1/r (I - u u^T) [t_B]x
    HAA = -K1 * ((u * TA.T + TA * u.T) / 2 - pA * I3)
    HBB = K1 * ((u * TB.T + TB * u.T) / 2 - pB * I3)
    H = sp.zeros(9, 9)
    H[0:3, 0:3] = Hdd
    H[0:3, 3:6] = HdA
    H[3:6, 0:3] = HdA.T
    H[0:3, 6:9] = HdB
    H[6:9, 0:3] = HdB.T
    H[3:6, 3:6] = HAA
    H[6:9, 6:9] = HBB
    return Kernel(
        "bend", "spatial",
        ["d_x", "d_y", "d_z", "thA_x", "thA_y", "thA_z", "thB_x", "thB_y", "thB_z"],
        [("d", tuple(D3)), ("tA", tuple(TA)), ("tB", tuple(TB)), ("k1", (K1,))],
        defs, E, g, _upper(H),
    )


def spatial_twist() -> Kernel:
    """Twist kernel: ``c = n_A.n_B``, ``m = n_A x n_B``."""
    m = vec("m")
    c = sp.Symbol("c", real=True)
    defs = [(c, dot(NA, NB))] + [(m[i], cross(NA, NB)[i]) for i in range(3)]
    I3 = sp.eye(3)
    E = K2 * (1 - c)
    g = list(-K2 * m) + list(K2 * m)
    HAA = -K2 * ((NB * NA.T + NA * NB.T) / 2 - c * I3)
    HAB = -K2 * (c * I3 - NB * NA.T)
    H = sp.zeros(6, 6)
    H[0:3, 0:3] = HAA
    H[3:6, 3:6] = HAA
    H[0:3, 3:6] = HAB
    H[3:6, 0:3] = HAB.T
    return Kernel(
        "twist", "spatial",
        ["thA_x", "thA_y", "thA_z", "thB_x", "thB_y", "thB_z"],
        [("nA", tuple(NA)), ("nB", tuple(NB)), ("k2", (K2,))],
        defs, E, g, _upper(H),
    )


def planar_stretch() -> Kernel:
    u = U2
    x, q, kq = sp.symbols("x q kq", real=True)
    defs = [(x, R - ELL), (q, K3 * x * IR), (kq, K3 - q)]
    E = K3 * x * x / 2
    g = list(K3 * x * u)
    H = q * sp.eye(2) + kq * u * u.T
    return Kernel(
        "stretch", "planar", ["d_x", "d_y"],
        [("d", tuple(D2)), ("ell", (ELL,)), ("k3", (K3,))],
        defs, E, g, _upper(H),
    )


def planar_bend() -> Kernel:
    u = U2
    a, w = vec("a", 2), vec("w", 2)
    pA, pB, s, mA, mB, c1, c2 = sp.symbols("pA pB s mA mB c1 c2", real=True)
    defs = (
        [(a[i], TA2[i] - TB2[i]) for i in range(2)]
        + [(pA, dot(TA2, u)), (pB, dot(TB2, u)), (s, pA - pB)]
        + [(w[i], a[i] - s * u[i]) for i in range(2)]
        + [(mA, cross2(TA2, u)), (mB, cross2(TB2, u))]
        + [(c1, K1 * IR), (c2, K1 * IR * IR)]
    )
    E = K1 * (2 - s)
    g = list(-c1 * w) + [-K1 * mA, K1 * mB]
    P = sp.eye(2) - u * u.T
    Hdd = c2 * (s * P + u * w.T + w * u.T)
    HdA = -c1 * (perp2(TA2) - mA * u)  # = -k1/r (I - u u^T) (e_z x t_A)
    HdB = c1 * (perp2(TB2) - mB * u)
    H = sp.zeros(4, 4)
    H[0:2, 0:2] = Hdd
    H[0:2, 2] = HdA
    H[2, 0:2] = HdA.T
    H[0:2, 3] = HdB
    H[3, 0:2] = HdB.T
    H[2, 2] = K1 * pA
    H[3, 3] = -K1 * pB
    return Kernel(
        "bend", "planar", ["d_x", "d_y", "thA", "thB"],
        [("d", tuple(D2)), ("tA", tuple(TA2)), ("tB", tuple(TB2)), ("k1", (K1,))],
        defs, E, g, _upper(H),
    )


SPATIAL = (spatial_stretch, spatial_bend, spatial_twist)
PLANAR = (planar_stretch, planar_bend)
