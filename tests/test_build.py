"""Tests of the tissue builders (paper section "Initial condition, connectivity")."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import Delaunay, Voronoi, cKDTree
from scipy.stats import ks_2samp

from equitissue.build import (
    _DiskSampler,
    ball_points,
    delaunay_links,
    link_lengths,
    mean_link_length,
    random_ball,
    random_sheet,
    random_slab,
    sheet_points,
    slab_points,
    triangular_links,
    triangular_points,
    triangular_sheet,
)
from equitissue.tissue import Tissue


def nearest_distances(points: np.ndarray) -> np.ndarray:
    d, _ = cKDTree(points).query(points, k=2)
    return d[:, 1]


def brute_delaunay_edges(points: np.ndarray, d_max: float) -> set[tuple[int, int]]:
    """Delaunay edges shorter than d_max, from the simplices, one Python tuple at a time."""
    edges = set()
    for simplex in Delaunay(points).simplices:
        for i, j in itertools.combinations(sorted(int(v) for v in simplex), 2):
            if np.linalg.norm(points[i] - points[j]) < d_max:
                edges.add((i, j))
    return edges


def naive_rsa(n: int, d_min: float, rng: np.random.Generator) -> np.ndarray:
    """Textbook random sequential addition, one dart at a time."""
    side, pts, k = np.sqrt(n), np.empty((n, 2)), 0
    while k < n:
        for x in rng.random((256, 2)) * side:
            if k == 0 or ((pts[:k] - x) ** 2).sum(axis=1).min() >= d_min**2:
                pts[k], k = x, k + 1
                if k == n:
                    break
    return pts


# ---------------------------------------------------------------- sheet points
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sheet_points_in_square_and_apart(seed):
    n = 1000
    p = sheet_points(n, seed=seed)
    assert p.shape == (n, 3) and p.dtype == np.float64
    assert np.all(p[:, 2] == 0.0)
    assert np.all(p[:, :2] >= 0.0) and np.all(p[:, :2] < np.sqrt(n))
    assert nearest_distances(p[:, :2]).min() >= 0.8


def test_sheet_points_custom_d_min():
    p = sheet_points(500, seed=3, d_min=0.5)
    assert nearest_distances(p[:, :2]).min() >= 0.5
    q = sheet_points(500, seed=3, d_min=0.0)  # no exclusion: plain uniform points
    assert q.shape == (500, 3) and np.all(q[:, :2] < np.sqrt(500))


def test_sheet_points_deterministic():
    a, b = sheet_points(800, seed=7), sheet_points(800, seed=7)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, sheet_points(800, seed=8))
    np.testing.assert_array_equal(a, sheet_points(800, rng=np.random.default_rng(7)))


def test_sheet_points_uniform_density():
    n = 4000
    p = sheet_points(n, seed=1)[:, :2]
    cells = np.floor(p / (np.sqrt(n) / 4)).astype(int)
    counts = np.bincount(cells[:, 0] * 4 + cells[:, 1], minlength=16)
    assert counts.sum() == n
    assert np.all(np.abs(counts - n / 16) < 0.1 * n / 16)


def test_sheet_points_match_naive_rsa():
    """Same nearest-neighbour distribution and link lengths as one-dart-at-a-time RSA."""
    seeds = range(8)
    ref = [naive_rsa(300, 0.8, np.random.default_rng(100 + s)) for s in seeds]
    ours = [sheet_points(300, seed=s)[:, :2] for s in seeds]
    ks = ks_2samp(
        np.concatenate([nearest_distances(p) for p in ref]), np.concatenate([nearest_distances(p) for p in ours])
    )
    assert ks.pvalue > 0.01
    mean_ref = np.mean([mean_link_length(p, delaunay_links(p)) for p in ref])
    mean_ours = np.mean([mean_link_length(p, delaunay_links(p)) for p in ours])
    assert abs(mean_ref - mean_ours) < 0.01


@pytest.mark.parametrize(("dim", "side", "jamming"), [(2, 120.0, 0.5470735), (3, 20.0, 0.3841)])
def test_saturation_is_rsa_jamming_limit(dim, side, jamming):
    """Run to saturation: the interior coverage is the known RSA jamming fraction."""
    sampler = _DiskSampler(np.full(dim, side), 1.0, False, int(side**dim))
    with pytest.raises(ValueError, match="cannot place"):
        sampler.fill(int(side**dim), np.random.default_rng(0))
    p = sampler.coords[:, : sampler.count].T
    assert nearest_distances(p).min() >= 1.0
    inner = ((p > 2.0) & (p < side - 2.0)).all(axis=1).sum()
    ball = np.pi / 4 if dim == 2 else np.pi / 6
    # statistical scatter of the interior coverage: ~0.3% (3D), ~0.1% (2D)
    assert inner * ball / (side - 4.0) ** dim == pytest.approx(jamming, abs=0.006)


def test_too_large_d_min_raises():
    with pytest.raises(ValueError, match="cannot place 400 particles"):
        sheet_points(400, d_min=1.0)
    with pytest.raises(ValueError, match="cannot place"):
        ball_points(300, d_min=1.2)
    with pytest.raises(ValueError, match="n must be"):
        sheet_points(-1)


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_tiny_sheets(n):
    p = sheet_points(n)
    links = delaunay_links(p)
    assert p.shape == (n, 3) and links.shape[1] == 2
    assert len(links) <= n * (n - 1) // 2


# ---------------------------------------------------------------- links
@pytest.mark.parametrize("seed", [0, 1])
def test_delaunay_links_are_the_short_delaunay_edges(seed):
    p = sheet_points(600, seed=seed)
    links = delaunay_links(p, d_max=2.0)
    assert links.dtype == np.int64 and links.ndim == 2 and links.shape[1] == 2
    assert np.all(links[:, 0] < links[:, 1])
    assert np.all(np.diff(links[:, 0] * 600 + links[:, 1]) > 0)  # unique, lexicographic
    assert set(map(tuple, links.tolist())) == brute_delaunay_edges(p[:, :2], 2.0)
    assert np.all(link_lengths(p, links) < 2.0)


def test_delaunay_links_are_voronoi_neighbours():
    p = sheet_points(500, seed=4)[:, :2]
    ridges = Voronoi(p).ridge_points
    expected = {tuple(sorted(map(int, r))) for r in ridges if np.linalg.norm(p[r[0]] - p[r[1]]) < 2.0}
    assert set(map(tuple, delaunay_links(p).tolist())) == expected


def test_delaunay_links_d_max_is_strict():
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    assert delaunay_links(p, d_max=2.0).tolist() == [[0, 1]]
    assert delaunay_links(p, d_max=2.5).tolist() == [[0, 1], [0, 2], [1, 2]]


def test_delaunay_links_degenerate_and_lattice_input():
    line = np.column_stack([np.arange(6.0), np.zeros(6), np.zeros(6)])
    assert delaunay_links(line).tolist() == [[i, i + 1] for i in range(5)]
    lattice = triangular_points(6, 5)
    np.testing.assert_array_equal(delaunay_links(lattice, d_max=1.5), triangular_links(6, 5))


def test_delaunay_links_dims():
    p = sheet_points(400, seed=2)
    bent = p.copy()
    bent[:, 2] = 0.3 * np.sin(p[:, 0] / 3.0)
    flat_links = delaunay_links(p)
    in_plane = delaunay_links(bent, dims=2)
    assert set(map(tuple, in_plane.tolist())) <= set(map(tuple, flat_links.tolist()))
    assert np.all(link_lengths(bent, in_plane) < 2.0)
    assert len(in_plane) > 0.97 * len(flat_links)
    assert set(map(tuple, delaunay_links(bent).tolist())) == brute_delaunay_edges(bent, 2.0)
    with pytest.raises(ValueError, match="dims"):
        delaunay_links(p[:, :2], dims=3)


@pytest.mark.parametrize("n", [400, 700, 1100])
def test_mean_link_length_near_paper(n):
    """Paper: the rule "yields a mean link length of d0 ~ 1.2"."""
    means = [mean_link_length(p, delaunay_links(p)) for p in (sheet_points(n, seed=s) for s in range(3))]
    assert all(1.1 < m < 1.3 for m in means)


def test_mean_link_length_empty():
    assert np.isnan(mean_link_length(np.zeros((2, 3)), np.zeros((0, 2), dtype=int)))


# ---------------------------------------------------------------- lattice
@pytest.mark.parametrize(("nx", "ny"), [(1, 1), (2, 2), (5, 4), (6, 7)])
def test_triangular_lattice(nx, ny):
    spacing = 1.5
    p = triangular_points(nx, ny, spacing)
    links = triangular_links(nx, ny)
    assert p.shape == (nx * ny, 3)
    assert len(links) == (nx - 1) * ny + (2 * nx - 1) * (ny - 1)
    np.testing.assert_allclose(link_lengths(p, links), spacing)
    brute = cKDTree(p).query_pairs(1.01 * spacing, output_type="ndarray")
    expected = np.unique(np.sort(brute, axis=1), axis=0) if len(brute) else brute.reshape(0, 2)
    np.testing.assert_array_equal(links, expected)
    if nx * ny > 1:
        assert nearest_distances(p).min() == pytest.approx(spacing)


def test_triangular_sheet_tissue():
    t = triangular_sheet(6, 5, spacing=1.2, k3=2.0)
    assert isinstance(t, Tissue)
    assert t.n_particles == 30 and t.n_links == 5 * 5 + 11 * 4
    np.testing.assert_allclose(t.rest_length, 1.2)
    np.testing.assert_allclose(t.k3, 2.0)
    degree = t.degree()
    assert degree.max() == 6 and degree.min() == 2


# ---------------------------------------------------------------- 3D
def test_slab_points_and_links():
    n, thickness = 1500, 3.0
    p = slab_points(n, thickness, seed=2)
    side = np.sqrt(n / thickness)
    assert p.shape == (n, 3)
    assert np.all(p >= 0.0) and np.all(p < [side, side, thickness])
    assert nearest_distances(p).min() >= 0.8
    links = delaunay_links(p)
    assert set(map(tuple, links.tolist())) == brute_delaunay_edges(p, 2.0)
    assert p[:, 2].max() - p[:, 2].min() > 2.5  # truly 3D


def test_ball_points_and_links():
    n = 1200
    p = ball_points(n, seed=5)
    radius = (3 * n / (4 * np.pi)) ** (1 / 3)
    assert p.shape == (n, 3)
    assert np.linalg.norm(p, axis=1).max() < radius
    assert nearest_distances(p).min() >= 0.8
    assert set(map(tuple, delaunay_links(p).tolist())) == brute_delaunay_edges(p, 2.0)
    np.testing.assert_array_equal(p, ball_points(n, seed=5))
    assert not np.allclose(p, ball_points(n, seed=6))


def test_ball_is_uniform_radially():
    n = 3000
    r = np.linalg.norm(ball_points(n, seed=1), axis=1)
    radius = (3 * n / (4 * np.pi)) ** (1 / 3)
    inner = (r < radius / 2 ** (1 / 3)).sum()  # half the volume
    assert abs(inner - n / 2) < 0.05 * n


# ---------------------------------------------------------------- Tissue builders
def test_random_sheet_is_stress_free_tissue():
    n = 700
    t = random_sheet(n, seed=3, k1=0.02, k3=1.5)
    assert isinstance(t, Tissue)
    assert t.n_particles == n
    p = sheet_points(n, seed=3)
    np.testing.assert_array_equal(t.positions, p)
    np.testing.assert_array_equal(t.links, delaunay_links(p))
    np.testing.assert_allclose(t.rest_length, link_lengths(p, t.links), rtol=1e-12)
    np.testing.assert_allclose(t.k1, 0.02)
    d0 = t.rest_length.mean()
    np.testing.assert_allclose(t.f_star, 1.5 * d0 / 3)  # F* = F0 / 3 = k3 d0 / 3


def test_random_sheet_keeps_isolated_particles():
    t = random_sheet(300, seed=0, d_max=0.9)
    assert t.n_particles == 300
    assert np.any(t.degree() == 0)


def test_random_slab_and_ball_tissues():
    slab = random_slab(800, thickness=3.0, seed=1)
    ball = random_ball(800, seed=1)
    for t in (slab, ball):
        assert isinstance(t, Tissue) and t.n_particles == 800
        np.testing.assert_allclose(t.rest_length, link_lengths(t.positions, t.links), rtol=1e-12)
        assert 1.1 < t.rest_length.mean() < 1.45


@pytest.mark.parametrize("builder", ["sheet", "slab", "ball", "lattice"])
def test_builders_are_stress_free(builder):
    """The paper's initial condition is stress free: every force and torque
    (hand-written paper-form forces) vanishes to 1e-12."""
    import equitissue as et

    t = {"sheet": lambda: et.random_sheet(300, seed=3), "slab": lambda: et.random_slab(200, seed=3),
         "ball": lambda: et.random_ball(200, seed=3), "lattice": lambda: et.triangular_sheet(8, 6)}[builder]()
    F, M = et.forces(t)
    assert t.n_links > 0
    assert np.abs(F).max() < 1e-12 and np.abs(M).max() < 1e-12
