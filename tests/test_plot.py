"""Every figure type renders to a PNG."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from equitissue.io.plot import link_colors, plot_displacements, plot_tissue  # noqa: E402


def test_link_colours_follow_the_paper_convention():
    c = link_colors(np.array([-1.0, 0.0, 1.0]), scale=1.0)
    assert c[0, 0] > c[0, 1] and c[0, 0] > c[0, 2]  # compression red
    assert c[1, 2] > c[1, 0] and c[1, 2] > c[1, 1]  # neutral blue
    assert c[2, 1] > c[2, 0] and c[2, 1] > c[2, 2]  # tension green


def test_figures_render(tmp_path):
    t = et.random_sheet(80, seed=1)
    loads = et.scenes.uniaxial(t, et.force_unit(t))
    r = et.equilibrate(t, loads)
    fig, axes = plt.subplots(1, 2, figsize=(8, 4))
    plot_tissue(r.tissue, axes[0], loads, reference=t, title="tissue")
    plot_displacements(t, r.tissue, axes[1], title="displacements")
    path = tmp_path / "fig.png"
    fig.savefig(path, dpi=60)
    plt.close(fig)
    image = plt.imread(path)
    assert image.shape[0] > 100 and image.shape[1] > 200
    assert image[..., :3].std() > 0.05  # something was drawn
