"""Tissue construction, validation and link edits."""

from __future__ import annotations

import numpy as np
import pytest

from equitissue import InvalidTissueError, Tissue, forces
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
