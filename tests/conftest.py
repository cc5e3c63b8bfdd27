"""Shared fixtures: small random 3D states and sheets."""

from __future__ import annotations

import numpy as np
import pytest

from equitissue import Tissue
from equitissue.mechanics.geometry import expmap


def random_state(n: int = 12, seed: int = 0, k2: float = 0.3) -> Tissue:
    """A random 3D tissue away from equilibrium: rotated particles, bent and
    twisted links, normals not perpendicular to the links."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 3, size=(n, 3))
    links = np.array([(i, j) for i in range(n) for j in range(i + 1, n)
                      if np.linalg.norm(pos[i] - pos[j]) < 1.8])
    t = Tissue(pos, links, k1=rng.uniform(0.05, 1, len(links)), k2=k2, k3=rng.uniform(0.5, 2, len(links)))
    t.orientations = expmap(rng.normal(scale=0.6, size=(n, 3)))
    t.positions = pos + rng.normal(scale=0.15, size=(n, 3))
    n0 = t.n0 + rng.normal(scale=0.4, size=t.n0.shape)
    t.n0 = n0 / np.linalg.norm(n0, axis=2, keepdims=True)
    t.rest_length = t.rest_length * rng.uniform(0.8, 1.2, len(links))
    t.validate()
    return t


@pytest.fixture
def state3d() -> Tissue:
    return random_state()
