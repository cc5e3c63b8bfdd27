"""Tissue construction, validation and link edits."""

from __future__ import annotations

import numpy as np
import pytest

from equitissue import InvalidTissueError, Tissue, forces, random_sheet
from equitissue.mechanics.geometry import expmap

POS = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.2]])
LINKS = np.array([[0, 1], [0, 2], [1, 3], [2, 3]])


def make(**kw):
    args = dict(positions=POS, links=LINKS)
    args.update(kw)
    return Tissue(**args)


def test_stress_free_default_geometry():
    t = make()
    F, M = forces(t)
    assert np.abs(F).max() < 1e-14 and np.abs(M).max() < 1e-14
    np.testing.assert_allclose(t.rest_length, t.link_lengths())
    # n is perpendicular to u and unit; the sheet rule gives e_z for in-plane links
    d, tA, tB, nA, nB = t.link_vectors()
    u = d / np.linalg.norm(d, axis=1)[:, None]
    assert np.abs(np.einsum("ij,ij->i", nA, u)).max() < 1e-14
    np.testing.assert_allclose(nA[0], [0, 0, 1])
    np.testing.assert_allclose(tA, u)
    np.testing.assert_allclose(tB, -u)


def test_stress_free_with_rotated_particles():
    R = expmap(np.random.default_rng(1).normal(size=(4, 3)))
    t = make(orientations=R)
    F, M = forces(t)
    assert np.abs(F).max() < 1e-14 and np.abs(M).max() < 1e-14


@pytest.mark.parametrize(
    "kw, field, index",
    [
        (dict(positions=np.where(np.arange(12).reshape(4, 3) == 7, np.nan, POS)), "positions", 2),
        (dict(links=[[0, 1], [0, 4]]), "links", 1),
        (dict(links=[[0, 1], [-1, 2]]), "links", 1),
        (dict(links=[[0, 1], [2, 2]]), "links", 1),
        (dict(links=[[0, 1], [1, 2], [1, 0]]), "links", 2),
        (dict(k1=[0.1, 0.1, -0.1, 0.1]), "k1", 2),
        (dict(k2=[0.1, np.nan, 0.1, 0.1]), "k2", 1),
        (dict(k3=[1, 1, 1, -1]), "k3", 3),
        (dict(rest_length=[1, -1, 1, 1]), "rest_length", 1),
        (dict(f_star=[1, 1, 0, 1]), "f_star", 2),
        (dict(f_star=[1, np.inf, 1, 1]), "f_star", 1),
        (dict(t0=np.tile([0.0, 0, 2], (4, 2, 1))), "t0", 0),
        (dict(n0=np.tile([0.0, 0, 1], (4, 2, 1)) * np.array([1, 1, 1, 0.5])[:, None, None]), "n0", 3),
    ],
)
def test_invalid_input_names_field_and_index(kw, field, index):
    with pytest.raises(InvalidTissueError) as err:
        make(**kw)
    assert err.value.field == field
    assert err.value.index == index
    assert f"{field}[{index}]" in str(err.value)


def test_orientation_not_rotation():
    R = np.tile(np.eye(3), (4, 1, 1))
    R[2] = np.diag([1, 1, -1.0])  # reflection
    with pytest.raises(InvalidTissueError, match=r"orientations\[2\]"):
        make(orientations=R)
    R[2] = np.eye(3)
    R[3, 0, 1] = 1e-7  # not orthogonal beyond 1e-9
    with pytest.raises(InvalidTissueError, match=r"orientations\[3\]"):
        make(orientations=R)


def test_nearly_coincident_particles():
    pos = POS.copy()
    pos[3] = pos[1] + 1e-9
    with pytest.raises(InvalidTissueError, match=r"links\[2\].*nearly coincident"):
        make(positions=pos)


def test_wrong_shapes():
    with pytest.raises(InvalidTissueError, match="positions"):
        Tissue(np.zeros((3, 2)), [])
    with pytest.raises(InvalidTissueError, match="links"):
        Tissue(POS, [[0, 1, 2]])
    with pytest.raises(InvalidTissueError, match="k1"):
        make(k1=[1, 2])


def test_add_links_stress_free_and_atomic():
    t = make()
    t.positions = t.positions + np.random.default_rng(0).normal(scale=0.05, size=(4, 3))
    before = {k: v.copy() for k, v in t.__dict__.items() if isinstance(v, np.ndarray)}
    F0, M0 = forces(t)
    new = t.add_links([[0, 3]])
    assert new.tolist() == [4] and t.n_links == 5
    F1, M1 = forces(t)  # the new link is stress free: forces unchanged
    np.testing.assert_allclose(F1, F0, atol=1e-14)
    np.testing.assert_allclose(M1, M0, atol=1e-14)
    # failed edits leave the tissue unchanged
    snapshot = {k: v.copy() for k, v in t.__dict__.items() if isinstance(v, np.ndarray)}
    for bad in ([[1, 2], [3, 0]], [[1, 1]], [[1, 9]]):
        with pytest.raises(InvalidTissueError):
            t.add_links(bad)
        for k, v in snapshot.items():
            np.testing.assert_array_equal(getattr(t, k), v)
    with pytest.raises(InvalidTissueError, match=r"links\[1\].*already linked"):
        t.add_links([[1, 2], [3, 0]])
    assert set(before) == set(snapshot)


def test_remove_links():
    t = make(k1=[0.1, 0.2, 0.3, 0.4])
    t.remove_links([1, 3])
    assert t.links.tolist() == [[0, 1], [1, 3]]
    np.testing.assert_allclose(t.k1, [0.1, 0.3])
    with pytest.raises(InvalidTissueError, match=r"indices\[0\]"):
        t.remove_links([5])
    with pytest.raises(InvalidTissueError, match="given twice"):
        t.remove_links([0, 0])
    assert t.n_links == 2


def test_add_links_needs_parameters_for_per_link_tissue():
    t = make(k1=[0.1, 0.2, 0.3, 0.4])
    with pytest.raises(InvalidTissueError, match="k1"):
        t.add_links([[0, 3]])
    t.add_links([[0, 3]], k1=0.5)
    assert t.k1[-1] == 0.5


def test_copy_is_deep():
    t = make()
    c = t.copy()
    c.positions[0, 0] = 99
    c.links[0, 0] = 3
    assert t.positions[0, 0] == 0 and t.links[0, 0] == 0


def test_default_f_star_is_F0_over_3():
    t = make()
    np.testing.assert_allclose(t.f_star, t.k3 * t.rest_length.mean() / 3)


def _arrays(t):
    return {k: v.copy() for k, v in t.__dict__.items() if isinstance(v, np.ndarray)}


def _assert_unchanged(t, snapshot):
    assert set(_arrays(t)) == set(snapshot)
    for k, v in snapshot.items():
        np.testing.assert_array_equal(getattr(t, k), v)


def test_cell_type_default_validation_and_copy():
    t = make()
    assert t.cell_type.dtype == np.int64 and t.cell_type.tolist() == [0, 0, 0, 0]
    t = make(cell_type=[0, 1, 2, 1])
    c = t.copy()
    c.cell_type[0] = 5
    assert t.cell_type.tolist() == [0, 1, 2, 1]
    assert t.with_state(t.positions, t.orientations).cell_type.tolist() == [0, 1, 2, 1]
    with pytest.raises(InvalidTissueError, match=r"cell_type\[2\].*non-negative"):
        make(cell_type=[0, 1, -1, 0])
    with pytest.raises(InvalidTissueError, match="cell_type.*integers"):
        make(cell_type=[0, 0.5, 0, 0])
    with pytest.raises(InvalidTissueError, match="cell_type.*shape"):
        make(cell_type=[0, 1])


def test_cell_type_round_trip_and_old_arrays_load_with_zeros():
    t = make(cell_type=[3, 0, 1, 2])
    back = Tissue.from_arrays(t.to_arrays())
    np.testing.assert_array_equal(back.cell_type, [3, 0, 1, 2])
    old = {k: v for k, v in t.to_arrays().items() if k != "tissue/cell_type"}
    np.testing.assert_array_equal(Tissue.from_arrays(old).cell_type, np.zeros(4, dtype=np.int64))


def test_add_particles_appends_and_is_atomic():
    t = make(cell_type=[0, 1, 0, 0], k1=[0.1, 0.2, 0.3, 0.4])
    R = expmap(np.array([[0.0, 0.0, 0.3]]))
    new = t.add_particles([[2.0, 0.0, 0.0]], orientations=R, cell_type=[4])
    assert new.tolist() == [4] and t.n_particles == 5 and t.n_links == 4
    np.testing.assert_array_equal(t.positions[4], [2.0, 0.0, 0.0])
    np.testing.assert_array_equal(t.orientations[4], R[0])
    assert t.cell_type.tolist() == [0, 1, 0, 0, 4]
    assert t.add_particles([[3.0, 0, 0], [4.0, 0, 0]]).tolist() == [5, 6]
    np.testing.assert_array_equal(t.orientations[5], np.eye(3))
    assert t.cell_type[5:].tolist() == [0, 0]
    snapshot = _arrays(t)
    bad_rot = np.stack([np.eye(3), 2 * np.eye(3)])
    cases = [
        (dict(positions=[[0.0, 0, np.nan], [1, 1, 1]]), r"positions\[0\]"),
        (dict(positions=[[0.0, 0]]), "positions.*shape"),
        (dict(positions=[[0.0, 0, 0], [1, 1, 1]], orientations=bad_rot), r"orientations\[1\]"),
        (dict(positions=[[0.0, 0, 0], [1, 1, 1]], cell_type=[0, -2]), r"cell_type\[1\]"),
    ]
    for kw, match in cases:
        with pytest.raises(InvalidTissueError, match=match):
            t.add_particles(**kw)
        _assert_unchanged(t, snapshot)


def test_remove_particles_renumbers_and_keeps_link_arrays():
    t = make(cell_type=[0, 1, 2, 3], k1=[0.1, 0.2, 0.3, 0.4], k3=[1.0, 2.0, 3.0, 4.0])
    t.rest_length = t.rest_length * np.array([1.0, 1.1, 1.2, 1.3])
    before = t.copy()
    parents = t.remove_particles([1])
    assert parents.tolist() == [0, 2, 3] and t.n_particles == 3
    assert t.cell_type.tolist() == [0, 2, 3]
    # links 0-1 and 1-3 are gone; 0-2 and 2-3 remain, renumbered to 0-1, 1-2
    assert t.links.tolist() == [[0, 1], [1, 2]]
    kept = [1, 3]
    for name in ("t0", "n0", "rest_length", "k1", "k2", "k3", "f_star"):
        np.testing.assert_array_equal(getattr(t, name), getattr(before, name)[kept])
    np.testing.assert_array_equal(t.positions, before.positions[parents])
    np.testing.assert_array_equal(t.orientations, before.orientations[parents])
    t.validate()
    snapshot = _arrays(t)
    for bad, match in (([7], r"indices\[0\].*out of range"), ([0, 0], r"indices\[1\].*twice"),
                       ([0.5], "integers")):
        with pytest.raises(InvalidTissueError, match=match):
            t.remove_particles(bad)
        _assert_unchanged(t, snapshot)


def test_remove_then_add_keeps_forces_of_surviving_links():
    rng = np.random.default_rng(2)
    t = make(k1=[0.1, 0.2, 0.3, 0.4])
    t.positions = t.positions + rng.normal(scale=0.05, size=(4, 3))
    t.orientations = expmap(rng.normal(scale=0.1, size=(4, 3)))
    # the surviving links keep their forces, and a new stress-free link adds none
    t.remove_particles([3])
    ref = t.copy()
    new = t.add_particles([[0.5, 0.5, 0.0]])
    t.add_links([[new[0], 0]], k1=0.5)
    F1, M1 = forces(t)
    Fr, Mr = forces(ref)
    np.testing.assert_allclose(F1[:3], Fr, atol=1e-14)
    np.testing.assert_allclose(M1[:3], Mr, atol=1e-14)
    assert np.abs(F1[3]).max() < 1e-14


def test_adjacency_is_built_once_per_link_set_and_follows_every_edit():
    t = random_sheet(60, seed=1)
    graph = t.adjacency()
    assert t.adjacency() is graph and t.copy().adjacency() is graph  # kept, shared by copies
    edited = t.copy()
    edited.remove_links([0, 5])
    assert edited.adjacency().nnz == graph.nnz - 4 and t.adjacency() is graph
    a, b = t.links[0]
    assert edited.adjacency()[a, b] == 0 and graph[a, b] == 1
    edited.links = edited.links[::-1].copy()  # a plain assignment is seen too
    assert (edited.adjacency() != graph).nnz == 4
    grown = t.copy()
    grown.add_particles(np.array([[50.0, 50.0, 0.0]]))
    assert grown.adjacency().shape == (61, 61)


def test_components_are_kept_per_link_set_and_shared_with_copies_made_before_use():
    from scipy.sparse.csgraph import connected_components

    t = random_sheet(60, seed=1)
    edited = t.copy()
    cut = np.flatnonzero((edited.links == 0).any(axis=1))  # isolate particle 0
    edited.remove_links(cut)
    work = edited.copy()  # copied before anything was computed: shares what is computed later
    n, labels = work.components()
    expected = connected_components(edited.adjacency(), directed=False)
    assert n == expected[0] == 2 and np.array_equal(labels, expected[1])
    assert edited.components()[1] is labels and not labels.flags.writeable
    assert t.components()[0] == 1 and work.copy().components()[1] is labels


def test_components_carried_over_link_edits_equal_a_fresh_traversal():
    """Edits derive the new components from the old ones (merges, removals that cannot split);
    splits and merges over a random sequence of edits equal connected_components of each set."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(3)
    splits = merges = carried = 0
    for seed in range(6):
        t = random_sheet(40, seed=seed)
        last = t.components()[0]
        for _ in range(60):
            if rng.random() < 0.6 and t.n_links > 1:
                t.remove_links(np.unique(rng.integers(0, t.n_links, size=rng.integers(1, 5))))
            else:
                a, b = rng.choice(t.n_particles, 2, replace=False)
                if (np.sort(t.links, axis=1) == sorted((a, b))).all(axis=1).any():
                    continue
                t.add_links([[a, b]])
            carried += t._known_components() is not None
            n, labels = t.components()
            a, b = t.links.T
            graph = sp.csr_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(t.n_particles,) * 2)
            expected = connected_components(graph, directed=False)
            assert n == expected[0] and np.array_equal(labels, expected[1]) and not labels.flags.writeable
            splits, merges, last = splits + (n > last), merges + (n < last), n
    assert splits >= 20 and merges >= 10 and carried >= 100  # most edits carried the components over
