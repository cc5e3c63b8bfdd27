"""Chord and Broyden steps: Newton directions from a kept factorisation.

Once a Newton step has cut the residual tenfold the Hessian barely changes
from one iterate to the next, and so (between plasticity events) from one
solve to the next. A chord (modified Newton) step solves with the last
factorisation ``K_f`` instead of a new one (:class:`~.factor_memory.Chord`,
corrected exactly for changed links by the Woodbury identity), improved by
Broyden's update (:func:`secant`). A chord step is kept only if it cuts the
residual by the workspace's ``chord_contraction``; otherwise Newton
refactorises, so the answer and its residual check are plain Newton's.
"""

from __future__ import annotations

import numpy as np

from .linesearch import armijo
from .problem import Point, Problem

__all__ = ["chord_step", "secant"]


def secant(z: np.ndarray, steps: list[np.ndarray]) -> np.ndarray:
    """Broyden's ("good") update of the chord direction ``z = -K_f^-1 g``.

    ``steps`` are the full steps taken since ``K_f`` (or its last Newton
    step) was factorised, each ``s_n = -B_n^-1 g_n``. With the Sherman-Morrison
    recursion of Kelley (1995, Algorithm brsol) the new step is
    ``z + sum_j s_{j+1} (s_j.z)/|s_j|^2`` scaled by ``1/(1 - s_n.z/|s_n|^2)``:
    superlinear instead of linear convergence of the chord iteration.

    Parameters
    ----------
    z : ndarray (n,)
        The chord direction on the free unknowns.
    steps : list of ndarray (n,)
        The steps since the factorisation, oldest first.

    Returns
    -------
    ndarray (n,)
        The Broyden direction.
    """
    for j in range(len(steps) - 1):
        z = z + steps[j + 1] * (float(steps[j] @ z) / float(steps[j] @ steps[j]))
    if steps:
        z = z / (1.0 - float(steps[-1] @ z) / float(steps[-1] @ steps[-1]))
    return z


def chord_step(prob: Problem, chord, steps: list[np.ndarray], g: np.ndarray, g_true: np.ndarray, start: Point):
    """One full chord step ``-K_f^-1 g`` with Broyden's update over ``steps``.

    Kept only if it descends, respects the step limits, passes
    :func:`~.linesearch.armijo` (or ``Pi`` cannot tell) and cuts the residual
    by ``chord_contraction``.

    Parameters
    ----------
    prob : Problem
        The solve (moves its working state).
    chord : Chord
        Solves with the kept factorisation.
    steps : list of ndarray
        Full steps since the factorisation (Broyden).
    g, g_true : ndarray (n,)
        Gradient with the pinned and soft unknowns zeroed, and the true one.
    start : Point
        The state the step starts from.

    Returns
    -------
    tuple or None
        ``(link terms at the new state, step)``, or None with the state restored.
    """
    with prob.record.phase("solve"):
        try:
            step = secant(chord.solve(-g), steps)
        except np.linalg.LinAlgError:
            return None
    if not np.all(np.isfinite(step)) or float(g @ step) >= 0:
        return None
    blocks = prob.layout.expand(step)
    if prob.rotation(blocks) > prob.max_rotation or \
            prob.link_change(blocks, prob.max_link_change) > prob.max_link_change:
        return None
    slope = float(g_true @ prob.layout.restrict(blocks))
    with prob.record.phase("line_search"):
        terms, pi = prob.trial(start.positions, start.orientations, blocks, 1.0, prob.torque_work(blocks))
        res1 = prob.residual(prob.gradient(terms.g))
    if armijo(pi, start.pi, slope) is not False and res1 <= prob.workspace.chord_contraction * start.residual:
        return terms, step
    prob.move(start.positions, start.orientations, blocks, 0.0)
    return None
