"""Backtracking line search on the energy ``Pi`` (Armijo), with a rule for
the last digits.

Near the solution the decrease of ``Pi`` predicted by a step falls below
the rounding noise of ``Pi`` itself; there a step is accepted if ``Pi`` did
not measurably rise and the residual fell (:func:`armijo` says which case
applies). Used by the Newton steps (:mod:`.newton`) and the chord steps
(:mod:`.chord`).
"""

from __future__ import annotations

import numpy as np

from .problem import Point, Problem

__all__ = ["armijo", "line_search", "pi_noise", "residual_line_search"]

_EPS = np.finfo(float).eps
#: Armijo's sufficient-decrease constant.
C1 = 1e-4


def pi_noise(pi0: float) -> float:
    """Rounding noise of ``Pi`` near ``pi0``: decreases below it cannot be resolved.

    Parameters
    ----------
    pi0 : float
        ``Pi`` at the start of the step (``F0 d0``).

    Returns
    -------
    float
        ``1e3 eps max(|pi0|, 1)``.
    """
    return 1e3 * _EPS * max(abs(pi0), 1.0)


def armijo(pi: float, pi0: float, predicted: float) -> bool | None:
    """Armijo's test ``Pi <= Pi0 + c1 predicted`` where ``Pi`` can resolve it.

    Parameters
    ----------
    pi, pi0 : float
        ``Pi`` after and before the step (``F0 d0``).
    predicted : float
        The first-order change ``alpha g.s`` (negative for a descent step).

    Returns
    -------
    bool or None
        True/False: the test's verdict; None: the predicted decrease is below
        the rounding noise and ``Pi`` did not move beyond it either (the
        caller decides by the residual). False for a non-finite ``pi``.
    """
    if not np.isfinite(pi):
        return False
    noise = pi_noise(pi0)
    if abs(predicted) > noise:
        return bool(pi <= pi0 + C1 * predicted)
    return None if abs(pi - pi0) <= 10 * noise else False


def line_search(prob: Problem, start: Point, step: np.ndarray, slope: float, max_trials: int = 40):
    """Backtrack from the full step, halving, until :func:`armijo` accepts.

    Parameters
    ----------
    prob : Problem
        The solve (moves its working state).
    start : Point
        The state the step starts from.
    step : ndarray (N, b)
        The step per particle block (translations, rotations).
    slope : float
        ``g.step``, the directional derivative of ``Pi``.
    max_trials : int, default 40
        Most halvings.

    Returns
    -------
    alpha : float
        Accepted step length (0.0 if none).
    terms : LinkTerms or None
        Link energy and gradient at the accepted state; None (state restored
        to ``start``) if no step length was accepted.
    """
    torque_work = prob.torque_work(step)
    alpha = 1.0
    with prob.record.phase("line_search"):
        for _ in range(max_trials):
            terms, pi = prob.trial(start.positions, start.orientations, step, alpha, torque_work)
            prob.record.stats["line_search_trials"] += 1
            verdict = armijo(pi, start.pi, alpha * slope)
            if verdict or (verdict is None and prob.residual(prob.gradient(terms.g)) < start.residual):
                return alpha, terms
            alpha *= 0.5
    prob.move(start.positions, start.orientations, step, 0.0)
    return 0.0, None


def residual_line_search(prob: Problem, start: Point, step: np.ndarray, contraction: float = 0.5):
    """Accept the full exact Newton step of an indefinite system if it contracts the residual.

    The step ``-K^-1 g`` need not lower ``Pi`` (at a saddle it must not). It
    is trusted only where Newton converges on its own, i.e. in the basin of
    the stationary point next to the current state: the full step must
    multiply the residual by at most ``contraction``. Otherwise (far from
    it, where the exact step of an indefinite system can wander) Newton
    descends on ``Pi`` instead.

    Parameters
    ----------
    prob : Problem
        The solve (moves its working state).
    start : Point
        The state the step starts from.
    step : ndarray (N, b)
        The step per particle block.
    contraction : float, default 0.5
        Largest accepted ratio of the new to the old residual.

    Returns
    -------
    alpha : float
        1.0 if accepted, else 0.0.
    terms : LinkTerms or None
        Link energy and gradient there; None (state restored) if rejected.
    """
    with prob.record.phase("line_search"):
        terms, pi = prob.trial(start.positions, start.orientations, step, 1.0, prob.torque_work(step))
        prob.record.stats["line_search_trials"] += 1
        res = prob.residual(prob.gradient(terms.g))
    if np.isfinite(pi) and res <= contraction * start.residual:
        return 1.0, terms
    prob.move(start.positions, start.orientations, step, 0.0)
    return 0.0, None
