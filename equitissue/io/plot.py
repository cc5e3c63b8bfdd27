"""Figures with matplotlib (optional dependency, extra ``plot``).

Links are coloured as in the paper's figure insets: compression red,
tension green, neutral (at rest length) blue.
"""

from __future__ import annotations

import numpy as np

__all__ = ["link_colors", "path", "plot_displacements", "plot_run", "plot_tissue", "strain_colorbar"]


def link_colors(strain: np.ndarray, scale: float | None = None) -> np.ndarray:
    """RGBA colours (L, 4) of links by strain, as in the paper's insets.

    Blue at zero strain, towards red for compression and green for tension,
    saturating at ``|strain| = scale`` (default: the 95th percentile of
    ``|strain|``).

    Parameters
    ----------
    strain : array_like (L,)
        Link strains ``(d - ell) / ell`` (dimensionless).
    scale : float, optional
        Strain at which the colour saturates.

    Returns
    -------
    ndarray (L, 4)
        RGBA colours in [0, 1], opaque.
    """
    s = np.asarray(strain, float)
    if scale is None:
        scale = float(np.percentile(np.abs(s), 95)) if s.size else 1.0
    x = np.clip(s / max(scale, 1e-12), -1.0, 1.0)
    blue = np.array([0.15, 0.25, 0.85])
    red = np.array([0.85, 0.1, 0.1])
    green = np.array([0.1, 0.65, 0.15])
    w = np.abs(x)[:, None]
    rgb = np.where(x[:, None] < 0, (1 - w) * blue + w * red, (1 - w) * blue + w * green)
    return np.concatenate([rgb, np.ones((len(s), 1))], axis=1)


def _strain_scale(tissue, scale: float | None) -> float:
    """The saturation strain of :func:`link_colors` for ``tissue`` (its default: 95th percentile)."""
    if scale is not None:
        return float(scale)
    strain = tissue.link_lengths() / tissue.rest_length - 1.0 if tissue.n_links else np.zeros(0)
    return max(float(np.percentile(np.abs(strain), 95)) if strain.size else 1.0, 1e-12)


def strain_colorbar(fig, ax, scale: float):
    """A colour bar of the link colouring (:func:`link_colors`) from ``-scale`` to ``scale``.

    Parameters
    ----------
    fig : matplotlib Figure
        The figure to add it to.
    ax : matplotlib Axes
        The axes it belongs to.
    scale : float
        Saturation strain (dimensionless).

    Returns
    -------
    matplotlib Colorbar
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    x = np.linspace(-scale, scale, 256)
    cmap = ListedColormap(link_colors(x, scale))
    mappable = ScalarMappable(norm=Normalize(-scale, scale), cmap=cmap)
    return fig.colorbar(mappable, ax=ax, label="link strain (d - ell)/ell: compression red, tension green",
                        shrink=0.8)


def plot_run(tissue, loads=None, *, reference=None, title: str | None = None, strain_scale: float | None = None):
    """The figure of a run: top view with a strain colour bar, and a side view (x, z) if the tissue is 3D.

    A tissue is 3D here when its z coordinates (or those of ``reference``)
    are not all equal, e.g. a bent plate.

    Parameters
    ----------
    tissue : Tissue
        The state to draw (cell sizes).
    loads : Loads, optional
        As in :func:`plot_tissue`.
    reference : Tissue, optional
        The undeformed state, drawn in grey.
    title : str, optional
        Figure title.
    strain_scale : float, optional
        Saturation strain of the link colours (default: 95th percentile).

    Returns
    -------
    matplotlib Figure

    Raises
    ------
    ImportError
        matplotlib is not installed (extra ``plot``).
    """
    import matplotlib.pyplot as plt

    three_d = np.ptp(tissue.positions[:, 2]) > 0 or (reference is not None and np.ptp(reference.positions[:, 2]) > 0)
    scale = _strain_scale(tissue, strain_scale)
    if three_d:
        fig, (top, side) = plt.subplots(2, 1, figsize=(7, 9), height_ratios=(3, 2), layout="constrained")
    else:
        fig, top = plt.subplots(figsize=(7, 6), layout="constrained")
    plot_tissue(tissue, top, loads, reference=reference, strain_scale=scale, title="top view (x, y)")
    strain_colorbar(fig, top, scale)
    if three_d:
        _side_view(side, tissue, reference, scale)
        strain_colorbar(fig, side, scale)
    if title:
        fig.suptitle(title)
    return fig


def _side_view(ax, tissue, reference, scale: float) -> None:
    """Links seen from the side (x, z), z not to scale."""
    from matplotlib.collections import LineCollection

    if reference is not None:
        ax.add_collection(LineCollection(reference.positions[reference.links][:, :, [0, 2]], colors="0.85",
                                         linewidths=0.5))
    strain = tissue.link_lengths() / tissue.rest_length - 1.0
    ax.add_collection(LineCollection(tissue.positions[tissue.links][:, :, [0, 2]],
                                     colors=link_colors(strain, scale), linewidths=0.6))
    ax.autoscale_view()
    ax.set_xlabel("x (cell sizes, ~10 um)")
    ax.set_ylabel("z (cell sizes, ~10 um; not to scale)")
    ax.set_title("side view (x, z)")


def plot_tissue(tissue, ax=None, loads=None, *, reference=None, arrows: bool = True,
                strain_scale: float | None = None, linewidth: float = 0.8, title: str | None = None):
    """Draw a tissue seen from above (x, y), links coloured by strain
    ``(d - ell) / ell``.

    Parameters
    ----------
    tissue : Tissue
        The state to draw (axes in cell sizes, ~10 um).
    ax : matplotlib Axes, optional
        Where to draw; default a new 6 x 6 inch figure.
    loads : Loads, optional
        External forces drawn as black arrows; constrained or anchored
        particles drawn as squares.
    reference : Tissue, optional
        Undeformed state drawn in light grey underneath.
    arrows : bool, default True
        Draw the external forces of ``loads``.
    strain_scale : float, optional
        Strain at which link colours saturate (:func:`link_colors`).
    linewidth : float, default 0.8
        Link line width (points).
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib Axes
        ``ax``.

    Raises
    ------
    ImportError
        matplotlib is not installed (extra ``plot``).
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6))
    if reference is not None:
        seg = reference.positions[reference.links][:, :, :2]
        ax.add_collection(LineCollection(seg, colors="0.85", linewidths=linewidth * 0.7))
    seg = tissue.positions[tissue.links][:, :, :2]
    strain = tissue.link_lengths() / tissue.rest_length - 1.0
    ax.add_collection(LineCollection(seg, colors=link_colors(strain, strain_scale), linewidths=linewidth))
    pos = tissue.positions
    ax.plot(pos[:, 0], pos[:, 1], ".", ms=1.5, color="0.3")
    if loads is not None:
        held = ~loads.free_translation.all(axis=1) | (loads.anchor_stiffness > 0)
        ax.plot(pos[held, 0], pos[held, 1], "s", ms=3, mfc="none", mec="k", mew=0.6)
        f = loads.forces[:, :2]
        on = np.abs(f).sum(axis=1) > 0
        if arrows and on.any():
            scale = np.abs(f[on]).max() / (0.04 * np.ptp(pos[:, 0]) + 1e-12)
            ax.quiver(pos[on, 0], pos[on, 1], f[on, 0], f[on, 1], angles="xy", scale_units="xy",
                      scale=scale, width=0.002, color="k")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (cell sizes, ~10 um)")
    ax.set_ylabel("y (cell sizes, ~10 um)")
    if title:
        ax.set_title(title)
    return ax


def plot_displacements(reference, tissue, ax=None, *, every: int = 1, title: str | None = None):
    """Arrows from each particle's position in ``reference`` to its position in ``tissue`` (x, y).

    The displacement field (paper Fig. 7c), coloured by its magnitude.

    Parameters
    ----------
    reference : Tissue
        Initial state.
    tissue : Tissue
        Displaced state (same particles).
    ax : matplotlib Axes, optional
        Where to draw; default a new 6 x 6 inch figure.
    every : int, default 1
        Draw every ``every``-th particle.
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib Axes
        ``ax`` (arrows true to scale, in cell sizes, with a colour bar).

    Raises
    ------
    ImportError
        matplotlib is not installed (extra ``plot``).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6))
    p0 = reference.positions[::every, :2]
    dp = tissue.positions[::every, :2] - p0
    mag = np.linalg.norm(dp, axis=1)
    q = ax.quiver(p0[:, 0], p0[:, 1], dp[:, 0], dp[:, 1], mag, angles="xy", scale_units="xy", scale=1.0,
                  cmap="viridis", width=0.003)
    plt.colorbar(q, ax=ax, label="displacement (cell sizes)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (cell sizes, ~10 um)")
    ax.set_ylabel("y (cell sizes, ~10 um)")
    if title:
        ax.set_title(title)
    return ax


def path(path, ax=None, *, xlabel: str = "parameter s", ylabel: str = "measure", title: str | None = None):
    """An equilibrium path: measure against parameter, stable parts solid, unstable ones dashed.

    Limit points are marked with triangles, bifurcations with circles
    (:class:`equitissue.Path`, :func:`equitissue.continuation`).

    Parameters
    ----------
    path : Path
        The continuation result.
    ax : matplotlib Axes, optional
        Where to draw; default a new 6 x 4.5 inch figure.
    xlabel, ylabel : str
        Axis labels (the parameter's and the measure's meaning and units).
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib Axes
        ``ax``.

    Raises
    ------
    ImportError
        matplotlib is not installed (extra ``plot``).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    s, m, stable = path.parameter, path.measure, path.stable
    cuts = np.flatnonzero(stable[1:] != stable[:-1]) + 1
    bounds = np.concatenate([[0], cuts, [len(s)]])
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        seg = slice(lo, min(hi + 1, len(s)))  # up to the next piece's first point (a located critical point)
        ax.plot(s[seg], m[seg], "-" if stable[lo] else "--", color="C0" if stable[lo] else "C3",
                label="stable" if stable[lo] else "unstable")
    for idx, marker, name in ((path.limit_points, "v", "limit point"), (path.bifurcations, "o", "bifurcation")):
        if len(idx):
            ax.plot(s[idx], m[idx], marker, color="k", mfc="none", linestyle="none", label=name)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), frameon=False)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    return ax
