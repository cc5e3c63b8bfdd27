"""Generated link kernels against independent numpy formulas and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from equitissue.mechanics.kernels import planar, spatial

# --------------------------------------------------------------------------- #
# random states and independent reference formulas
# --------------------------------------------------------------------------- #


def _unit(rng, n, dim=3):
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_links(n=40, seed=0):
    """Random 3D links: unit t, unit n (not perpendicular to u), |d| in 0.5..2."""
    rng = np.random.default_rng(seed)
    d = _unit(rng, n) * rng.uniform(0.5, 2.0, n)[:, None]
    s = dict(
        d=d, tA=_unit(rng, n), tB=_unit(rng, n), nA=_unit(rng, n), nB=_unit(rng, n),
        ell=rng.uniform(0.5, 2.0, n), k1=rng.uniform(0.2, 2.0, n),
        k2=rng.uniform(0.2, 2.0, n), k3=rng.uniform(0.2, 2.0, n),
    )
    # push n_A away from the plane normal to u: n_A is never perpendicular to u here
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    c = np.sum(s["nA"] * u, axis=1)
    nA = s["nA"] + 0.2 * np.where(c < 0, -1.0, 1.0)[:, None] * u
    s["nA"] = nA / np.linalg.norm(nA, axis=1, keepdims=True)
    assert np.min(np.abs(np.sum(s["nA"] * u, axis=1))) > 0.1
    return s


def stress_free_links(n=20, seed=1):
    """t_A = u, t_B = -u, n_A = n_B, |d| = ell: no force, no torque."""
    s = random_links(n, seed)
    d = s["d"]
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    s.update(tA=u.copy(), tB=-u, nB=s["nA"].copy(), ell=np.linalg.norm(d, axis=1))
    return s


def paper_forces(s):
    """Paper-form forces and torques, coordinate-free (eqs MA, MB, Fpara, torq_balance)."""
    d = s["d"]
    r = np.linalg.norm(d, axis=1)
    u = d / r[:, None]
    MA = s["k1"][:, None] * np.cross(s["tA"], u) + s["k2"][:, None] * np.cross(s["nA"], s["nB"])
    MB = -s["k1"][:, None] * np.cross(s["tB"], u) + s["k2"][:, None] * np.cross(s["nB"], s["nA"])
    FA = (s["k3"] * (r - s["ell"]))[:, None] * u - np.cross(u, MA + MB) / r[:, None]
    return FA, -FA, MA, MB


def ref_energies(s):
    """Independent energies: (stretch, bend, twist)."""
    d = s["d"]
    r = np.linalg.norm(d, axis=1)
    u = d / r[:, None]
    st = 0.5 * s["k3"] * (r - s["ell"]) ** 2
    be = s["k1"] * (2.0 - np.sum(s["tA"] * u, axis=1) + np.sum(s["tB"] * u, axis=1))
    tw = s["k2"] * (1.0 - np.sum(s["nA"] * s["nB"], axis=1))
    return st, be, tw


def perturbed(s, x):
    """State moved by x = (dd, thA, thB) (L, 9): d + dd, exact rotations of t and n."""
    RA = Rotation.from_rotvec(x[:, 3:6])
    RB = Rotation.from_rotvec(x[:, 6:9])
    out = dict(s)
    out["d"] = s["d"] + x[:, 0:3]
    out["tA"], out["nA"] = RA.apply(s["tA"]), RA.apply(s["nA"])
    out["tB"], out["nB"] = RB.apply(s["tB"]), RB.apply(s["nB"])
    return out


def kernel_total(s):
    """Total (E, g, H) in (d, thA, thB) from the three spatial kernels."""
    Es, gs, Hs = spatial.stretch_egh(s["d"], s["ell"], s["k3"])
    Eb, gb, Hb = spatial.bend_egh(s["d"], s["tA"], s["tB"], s["k1"])
    Et, gt, Ht = spatial.twist_egh(s["nA"], s["nB"], s["k2"])
    g = gb.copy()
    g[:, 0:3] += gs
    g[:, 3:9] += gt
    H = Hb.copy()
    H[:, 0:3, 0:3] += Hs
    H[:, 3:9, 3:9] += Ht
    return Es + Eb + Et, g, H


def fd_hessian(energy, s, h=1e-4):
    """Second central differences of energy(perturbed(s, x)) at x = 0, (L, 9, 9)."""
    L = len(s["d"])
    H = np.empty((L, 9, 9))
    for i in range(9):
        for j in range(i, 9):
            acc = 0.0
            for si, sj, w in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)):
                x = np.zeros((L, 9))
                x[:, i] += si * h
                x[:, j] += sj * h
                acc = acc + w * energy(perturbed(s, x))
            H[:, i, j] = H[:, j, i] = acc / (4 * h * h)
    return H


def paper_gradient(s):
    """(dE/dd, dE/dthA, dE/dthB) = (F_A, -M_A, -M_B) from the paper formulas."""
    FA, _, MA, MB = paper_forces(s)
    return np.concatenate([FA, -MA, -MB], axis=1)


def fd_torque_jacobian(s, h=1e-5):
    """K[:, i, j] = d/dx_j of the paper gradient at the perturbed state (exact rotations)."""
    L = len(s["d"])
    K = np.empty((L, 9, 9))
    for j in range(9):
        x = np.zeros((L, 9))
        x[:, j] = h
        K[:, :, j] = (paper_gradient(perturbed(s, x)) - paper_gradient(perturbed(s, -x))) / (2 * h)
    return K


def skew(a):
    S = np.zeros(a.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


def assert_close(a, b, rel, what=""):
    scale = max(np.max(np.abs(a)), np.max(np.abs(b)), 1e-300)
    err = np.max(np.abs(a - b))
    assert err <= rel * scale, f"{what}: max error {err:.3e} vs scale {scale:.3e}"


# --------------------------------------------------------------------------- #
# (a) gradients are the paper's forces and torques
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_is_paper_force_and_torque(seed):
    s = random_links(seed=seed)
    FA, FB, MA, MB = paper_forces(s)
    _, g, _ = kernel_total(s)
    # d = r_B - r_A: dE/dr_A = -g_d, dE/dr_B = +g_d, and F = -dE/dr
    dE_drA, dE_drB = -g[:, 0:3], g[:, 0:3]
    assert_close(-dE_drA, FA, 1e-12, "F_A")
    assert_close(-dE_drB, FB, 1e-12, "F_B")
    assert_close(-g[:, 3:6], MA, 1e-12, "M_A")
    assert_close(-g[:, 6:9], MB, 1e-12, "M_B")
    # per term: bend and twist torques separately
    _, gb = spatial.bend_eg(s["d"], s["tA"], s["tB"], s["k1"])
    _, gt = spatial.twist_eg(s["nA"], s["nB"], s["k2"])
    u = s["d"] / np.linalg.norm(s["d"], axis=1, keepdims=True)
    assert_close(-gb[:, 3:6], s["k1"][:, None] * np.cross(s["tA"], u), 1e-12, "bend M_A")
    assert_close(-gt[:, 0:3], s["k2"][:, None] * np.cross(s["nA"], s["nB"]), 1e-12, "twist M_A")
    # link balance (eq torq_balance) holds for the kernel forces
    res = MA + MB + np.cross(s["d"], -g[:, 0:3])
    assert np.max(np.abs(res)) < 1e-12 * np.max(np.abs(MA))


def test_energies_match_reference():
    s = random_links(seed=3)
    st, be, tw = ref_energies(s)
    np.testing.assert_allclose(spatial.stretch_e(s["d"], s["ell"], s["k3"]), st, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(spatial.bend_e(s["d"], s["tA"], s["tB"], s["k1"]), be, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(spatial.twist_e(s["nA"], s["nB"], s["k2"]), tw, rtol=1e-13, atol=1e-14)


# --------------------------------------------------------------------------- #
# (b) Hessians are second derivatives under exact rotations
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("term", ["stretch", "bend", "twist", "total"])
def test_hessian_matches_finite_differences(term):
    s = random_links(n=25, seed=4)

    def energy(state):
        st, be, tw = ref_energies(state)
        return {"stretch": st, "bend": be, "twist": tw, "total": st + be + tw}[term]

    L = len(s["d"])
    H = np.zeros((L, 9, 9))
    if term in ("stretch", "total"):
        H[:, 0:3, 0:3] += spatial.stretch_egh(s["d"], s["ell"], s["k3"])[2]
    if term in ("bend", "total"):
        H += spatial.bend_egh(s["d"], s["tA"], s["tB"], s["k1"])[2]
    if term in ("twist", "total"):
        H[:, 3:9, 3:9] += spatial.twist_egh(s["nA"], s["nB"], s["k2"])[2]
    Hfd = fd_hessian(energy, s)
    assert_close(H, Hfd, 1e-6, term)
    assert np.array_equal(H, np.swapaxes(H, 1, 2))


def test_hessian_without_second_order_term_would_fail():
    """Sanity of the FD check: the first-order-only theta-theta block is detectably wrong."""
    s = random_links(n=25, seed=5)
    Eb, gb, Hb = spatial.bend_egh(s["d"], s["tA"], s["tB"], s["k1"])
    Hfd = fd_hessian(lambda st: ref_energies(st)[1], s)
    wrong = Hb.copy()
    wrong[:, 3:9, 3:9] = 0.0  # what v + theta x v alone gives (linear in theta)
    err = np.max(np.abs(wrong - Hfd))
    assert err > 1e-2 * np.max(np.abs(Hfd))


# --------------------------------------------------------------------------- #
# (c) Hessian versus the finite-difference Jacobian of the torques
# --------------------------------------------------------------------------- #


def test_torque_jacobian_differs_by_torque_term_away_from_equilibrium():
    s = random_links(n=25, seed=6)
    _, g, H = kernel_total(s)
    K = fd_torque_jacobian(s)
    _, _, MA, MB = paper_forces(s)
    D = K - H
    scale = np.max(np.abs(H))
    # they differ visibly ...
    assert np.max(np.abs(D)) > 1e-2 * scale
    # ... by exactly blockdiag(0, 1/2 [M_A]x, 1/2 [M_B]x)
    expected = np.zeros_like(D)
    expected[:, 3:6, 3:6] = 0.5 * skew(MA)
    expected[:, 6:9, 6:9] = 0.5 * skew(MB)
    assert_close(D, expected, 1e-6, "K - H")
    # and H is the symmetric part of K
    assert_close(H, 0.5 * (K + np.swapaxes(K, 1, 2)), 1e-6, "sym(K)")


def test_torque_jacobian_equals_hessian_at_stress_free_state():
    s = stress_free_links()
    E, g, H = kernel_total(s)
    assert np.max(np.abs(g)) < 1e-13
    assert np.max(np.abs(E)) < 1e-13
    K = fd_torque_jacobian(s)
    assert_close(K, H, 1e-6, "K vs H")
    # H is not trivial there: it is the stiffness of the straight link
    assert np.max(np.abs(H)) > 0.1


# --------------------------------------------------------------------------- #
# (d) planar kernels are the spatial ones restricted to the plane
# --------------------------------------------------------------------------- #


def random_planar(n=40, seed=7):
    rng = np.random.default_rng(seed)
    d2 = _unit(rng, n, 2) * rng.uniform(0.5, 2.0, n)[:, None]
    return dict(
        d=d2, tA=_unit(rng, n, 2), tB=_unit(rng, n, 2), ell=rng.uniform(0.5, 2.0, n),
        k1=rng.uniform(0.2, 2.0, n), k2=rng.uniform(0.2, 2.0, n), k3=rng.uniform(0.2, 2.0, n),
        sign=rng.choice([-1.0, 1.0], size=(n, 2)),
    )


def _lift(v):
    return np.concatenate([v, np.zeros((len(v), 1))], axis=1)


def test_planar_equals_restricted_spatial():
    p = random_planar()
    d3, tA3, tB3 = _lift(p["d"]), _lift(p["tA"]), _lift(p["tB"])
    idx = [0, 1, 5, 8]
    Ep, gp, Hp = planar.bend_egh(p["d"], p["tA"], p["tB"], p["k1"])
    Es, gs, Hs = spatial.bend_egh(d3, tA3, tB3, p["k1"])
    assert_close(Ep, Es, 1e-14, "bend E")
    assert_close(gp, gs[:, idx], 1e-14, "bend g")
    assert_close(Hp, Hs[:, idx][:, :, idx], 1e-14, "bend H")
    # the other spatial gradient components vanish for a planar state
    others = [i for i in range(9) if i not in idx]
    assert np.max(np.abs(gs[:, others])) < 1e-14
    Ep, gp, Hp = planar.stretch_egh(p["d"], p["ell"], p["k3"])
    Es, gs, Hs = spatial.stretch_egh(d3, p["ell"], p["k3"])
    assert_close(Ep, Es, 1e-14, "stretch E")
    assert_close(gp, gs[:, :2], 1e-14, "stretch g")
    assert_close(Hp, Hs[:, :2, :2], 1e-14, "stretch H")


def test_planar_twist_drops_out():
    p = random_planar(seed=8)
    n = len(p["d"])
    nA = np.zeros((n, 3))
    nB = np.zeros((n, 3))
    nA[:, 2], nB[:, 2] = p["sign"][:, 0], p["sign"][:, 1]
    E, g, H = spatial.twist_egh(nA, nB, p["k2"])
    np.testing.assert_array_equal(E, p["k2"] * (1 - p["sign"][:, 0] * p["sign"][:, 1]))
    z = [2, 5]
    assert np.max(np.abs(g[:, z])) == 0.0
    assert np.max(np.abs(H[:, z][:, :, z])) == 0.0


def test_planar_hessian_matches_exact_rotation_fd():
    p = random_planar(n=20, seed=9)

    def energy(d, phA, phB):
        r = np.linalg.norm(d, axis=1)
        u = d / r[:, None]

        def rot(v, a):
            c, s_ = np.cos(a), np.sin(a)
            return np.stack([c * v[:, 0] - s_ * v[:, 1], s_ * v[:, 0] + c * v[:, 1]], axis=1)

        tA, tB = rot(p["tA"], phA), rot(p["tB"], phB)
        be = p["k1"] * (2 - np.sum(tA * u, axis=1) + np.sum(tB * u, axis=1))
        return be + 0.5 * p["k3"] * (r - p["ell"]) ** 2

    E, g, H = planar.bend_egh(p["d"], p["tA"], p["tB"], p["k1"])
    Es, gs, Hs = planar.stretch_egh(p["d"], p["ell"], p["k3"])
    g = g.copy()
    H = H.copy()
    g[:, :2] += gs
    H[:, :2, :2] += Hs
    h = 1e-4
    n = len(p["d"])

    def at(x):
        return energy(p["d"] + x[:, :2], x[:, 2], x[:, 3])

    Hfd = np.empty((n, 4, 4))
    gfd = np.empty((n, 4))
    for i in range(4):
        e = np.zeros((n, 4))
        e[:, i] = h
        gfd[:, i] = (at(e) - at(-e)) / (2 * h)
        for j in range(4):
            f = np.zeros((n, 4))
            f[:, j] = h
            Hfd[:, i, j] = (at(e + f) - at(e - f) - at(f - e) + at(-e - f)) / (4 * h * h)
    assert_close(g, gfd, 1e-7, "planar g")
    assert_close(H, Hfd, 1e-6, "planar H")


# --------------------------------------------------------------------------- #
# (e) E-only / (E, g) agree with (E, g, H); output contract
# --------------------------------------------------------------------------- #


def _calls(s, p):
    return [
        (spatial.stretch_e, spatial.stretch_eg, spatial.stretch_egh, (s["d"], s["ell"], s["k3"])),
        (spatial.bend_e, spatial.bend_eg, spatial.bend_egh, (s["d"], s["tA"], s["tB"], s["k1"])),
        (spatial.twist_e, spatial.twist_eg, spatial.twist_egh, (s["nA"], s["nB"], s["k2"])),
        (planar.stretch_e, planar.stretch_eg, planar.stretch_egh, (p["d"], p["ell"], p["k3"])),
        (planar.bend_e, planar.bend_eg, planar.bend_egh, (p["d"], p["tA"], p["tB"], p["k1"])),
    ]


def test_e_and_eg_agree_with_egh():
    s, p = random_links(seed=10), random_planar(seed=10)
    for fe, feg, fegh, args in _calls(s, p):
        E, g, H = fegh(*args)
        E1 = fe(*args)
        E2, g2 = feg(*args)
        np.testing.assert_allclose(E1, E, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(E2, E, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(g2, g, rtol=1e-14, atol=1e-15)


def test_output_contract_and_blocking():
    n = 2 * spatial.CHUNK + 37  # several blocks, last one partial
    s, p = random_links(n=n, seed=11), random_planar(n=n, seed=11)
    for _fe, _feg, fegh, args in _calls(s, p):
        E, g, H = fegh(*args)
        m = g.shape[1]
        assert E.shape == (n,) and g.shape == (n, m) and H.shape == (n, m, m)
        for a in (E, g, H):
            assert a.dtype == np.float64 and a.flags.c_contiguous and a.flags.owndata
            assert np.all(np.isfinite(a))
        assert np.array_equal(H, np.swapaxes(H, 1, 2))
        # blocking does not change the per-link values
        sub = slice(spatial.CHUNK - 3, spatial.CHUNK + 3)
        E1, g1, H1 = fegh(*[a[sub] for a in args])
        np.testing.assert_array_equal(E1, E[sub])
        np.testing.assert_array_equal(g1, g[sub])
        np.testing.assert_array_equal(H1, H[sub])
        # empty input
        E0, g0, H0 = fegh(*[a[:0] for a in args])
        assert E0.shape == (0,) and g0.shape == (0, m) and H0.shape == (0, m, m)


def test_scalar_parameters_broadcast():
    s = random_links(n=10, seed=12)
    E1, g1, H1 = spatial.bend_egh(s["d"], s["tA"], s["tB"], 0.7)
    E2, g2, H2 = spatial.bend_egh(s["d"], s["tA"], s["tB"], np.full(10, 0.7))
    np.testing.assert_array_equal(H1, H2)
    np.testing.assert_array_equal(g1, g2)
    np.testing.assert_array_equal(E1, E2)
