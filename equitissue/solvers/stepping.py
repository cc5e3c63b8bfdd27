"""Adaptive stepping along a path of equilibria (continuation).

A problem too hard for one Newton solve (a large load, a large change of
rest lengths, a removed load-bearing link) is reached through equilibria at
intermediate values of a path parameter ``s`` in ``[0, 1]`` (``s = 1`` is the
problem asked for), each solve warm-started from the last:

* start with the step ``first``;
* after a converged step: double it (at most ``max_step``);
* after a failed one: halve it and retry from the last equilibrium; give up
  below ``min_step``.

The arithmetic is fixed (no tolerances, no clocks), so a run repeats bit for
bit. Used by the load stepping of :func:`equitissue.equilibrate`, the
re-equilibration of the plasticity layer after a hard event, and the
studies' large-load scenes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Stepping", "follow"]


@dataclass
class Stepping:
    """Outcome of :func:`follow`.

    Attributes
    ----------
    result : Equilibrium or None
        The last solve: converged at ``s = 1`` on success, else the failed
        attempt; None if ``solve`` reported that no equilibrium exists.
    reached : float
        Parameter value of the last converged equilibrium (0: none).
    state : Tissue
        That equilibrium's tissue (the start if none converged).
    steps : int
        Number of solves.
    iterations : int
        Newton iterations summed over all solves.
    """

    result: object
    reached: float
    state: object
    steps: int
    iterations: int

    @property
    def converged(self) -> bool:
        """True if the path reached ``s = 1`` with a converged solve."""
        return self.reached == 1.0 and self.result is not None and bool(self.result.converged)


def follow(solve: Callable[[object, float], object], start, *, first: float = 1 / 8,
           max_step: float = 0.5, min_step: float = 1 / 256) -> Stepping:
    """Follow equilibria from ``s = 0`` (``start``) to ``s = 1`` in adaptive steps.

    Parameters
    ----------
    solve : callable
        ``solve(state, s) -> Equilibrium or None``: the equilibrium at
        parameter ``s``, warm-started from ``state`` (the last converged
        tissue); None means no equilibrium exists (the path stops).
    start : Tissue
        The equilibrium at ``s = 0``.
    first, max_step, min_step : float
        First step, largest step, smallest step before giving up (fractions
        of the path).

    Returns
    -------
    Stepping
        The last solve, how far the path got and what it cost.

    Raises
    ------
    ValueError
        The steps are not ``0 < min_step <= first <= max_step <= 1``.
    """
    if not 0 < min_step <= first <= max_step <= 1:
        raise ValueError(f"need 0 < min_step <= first <= max_step <= 1, got {min_step}, {first}, {max_step}")
    done, step, state, steps, iterations = 0.0, first, start, 0, 0
    while True:
        target = min(1.0, done + step)
        result = solve(state, target)
        steps += 1
        if result is None:
            return Stepping(None, done, state, steps, iterations)
        iterations += result.iterations
        if result.converged:
            done, state = target, result.tissue
            if done == 1.0:
                return Stepping(result, done, state, steps, iterations)
            step = min(2 * step, max_step)
        else:
            step /= 2
            if step < min_step:
                return Stepping(result, done, state, steps, iterations)
