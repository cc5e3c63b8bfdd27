"""The kept factorisation on free sheets: chord steps across a change of the zero-mode pins.

A free sheet (no loads, anchors or constraints: Figs. 7 and 8) has rigid-body zero modes, which
Newton removes by pinning a few unknowns per connected component, chosen by pivoted QR of the
component's rigid modes (:func:`equitissue.solvers.dofs.zero_mode_pins`). The choice depends on
the positions, so after most events it differs from the one the kept factorisation was made with,
and :class:`~equitissue.solvers.factor_memory.FactorMemory` then refuses the chord step: on free
sheets every event cost a refactorisation (issue 13).

Two pin sets of the same component give solutions of the same singular system that differ only
by a rigid motion. :class:`FreeSheetMemory` therefore solves with the kept factor in its own pins
and moves the result along the rigid modes ``V`` so that it vanishes on the new pins:

* the right-hand side on the new pins (zeroed by Newton) is recovered from the balance of the
  internal forces of a free body, ``V^T g = 0`` (translation and rotation invariance of the link
  energy, docs/design.md section 1), and set to zero on the kept pins;
* the kept factor (with its Woodbury correction for changed links) solves it;
* ``y <- y + V c`` with ``V_pins c = -y_pins`` per component.

The step is a chord step like any other: Newton keeps it only if it cuts the residual by the
workspace's ``chord_contraction`` and refactorises otherwise, so equilibria are reached to the same
tolerance. It is used only when the run has no loads at all, and only when every component keeps
its number of pins (no particle detached since the factorisation).
"""

from __future__ import annotations

import numpy as np

from ..solvers.dofs import rigid_modes
from ..solvers.factor_memory import Chord, FactorMemory

__all__ = ["FreeSheetMemory", "RegaugedChord"]


class RegaugedChord:
    """A kept factor's chord solve, moved from its own zero-mode pins to the current ones.

    Parameters
    ----------
    base : Chord
        The kept factorisation (with its Woodbury correction) in its own pins.
    old, new : ndarray of int
        The kept and the current pinned free unknowns.
    groups : list of tuple
        Per connected component with pins, ``(rows, V, at_old, at_new)``: its free unknowns,
        its rigid modes there (rows x k), and the positions of its kept and current pins in
        ``rows``.
    """

    def __init__(self, base: Chord, old: np.ndarray, new: np.ndarray, groups: list) -> None:
        self.base, self.old, self.new, self.groups = base, old, new, groups
        self._balance = [self._balance_of(rows, V, at_new) for rows, V, _, at_new in groups]

    @staticmethod
    def _balance_of(rows: np.ndarray, V: np.ndarray, at_new: np.ndarray) -> tuple:
        """What :meth:`solve` needs of one component, computed once per chord (it serves several steps):
        ``(new pin rows, V_pins^T, other rows, V_others^T, V_pins, rows, V)``."""
        rest = np.ones(len(rows), bool)
        rest[at_new] = False
        return rows[at_new], V[at_new].T, rows[rest], V[rest].T, V[at_new], rows, V

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``K^-1 rhs`` on the current pins (``rhs`` zero there, as Newton passes it).

        Parameters
        ----------
        rhs : ndarray (n,)
            Minus the gradient of ``Pi`` on the free unknowns, zero on the current pins.

        Returns
        -------
        ndarray (n,)
            The chord direction, zero on the current pins.

        Raises
        ------
        numpy.linalg.LinAlgError
            A singular pin block or Woodbury capacitance matrix.
        """
        rhs = np.array(rhs, dtype=float)
        for pins, VpT, others, VoT, *_ in self._balance:  # the balance V^T g = 0 gives g on the new pins
            rhs[pins] = np.linalg.solve(VpT, -VoT @ rhs[others])
        rhs[self.old] = 0.0
        y = np.asarray(self.base.solve(rhs), dtype=float).copy()
        for pins, _, _, _, Vp, rows, V in self._balance:
            y[rows] += V @ np.linalg.solve(Vp, -y[pins])
        return y


class FreeSheetMemory(FactorMemory):
    """:class:`~equitissue.solvers.factor_memory.FactorMemory` whose chord steps survive a change of pins.

    For runs without any loads (module docstring); otherwise identical to its base class
    (checkpoint state included).
    """

    def chord(self, layout, clamp: np.ndarray, tissue, solver, planar: bool, twist: bool):
        """A chord for the current state, across a change of the zero-mode pins when needed.

        Parameters
        ----------
        layout, clamp, tissue, solver, planar, twist :
            As :meth:`FactorMemory.chord`.

        Returns
        -------
        Chord or RegaugedChord or None
            None when the kept factorisation does not apply.
        """
        return self._in_pins(layout, clamp, tissue, planar,
                             lambda pins: FactorMemory.chord(self, layout, pins, tissue, solver, planar, twist))

    def stale(self, layout, clamp: np.ndarray, tissue, solver):
        """The kept factor alone (:meth:`FactorMemory.stale`), across a change of the zero-mode pins when needed.

        In the current pins it solves with the kept matrix's block of the unknowns that are not
        pinned now, so it stays symmetric positive definite: a preconditioner. (Exactly so where
        the rigid modes are null vectors of the kept matrix; at the equilibrium it was factorised
        at, to that solve's tolerance.)

        Parameters
        ----------
        layout, clamp, tissue, solver :
            As :meth:`FactorMemory.stale`.

        Returns
        -------
        Chord or RegaugedChord or None
            None when the kept factorisation does not apply.
        """
        return self._in_pins(layout, clamp, tissue, layout.planar,
                             lambda pins: FactorMemory.stale(self, layout, pins, tissue, solver))

    def _in_pins(self, layout, clamp: np.ndarray, tissue, planar: bool, kept):
        """``kept(pins)`` (the base class's solve on the kept factor) for the current pins ``clamp``: as it is
        when they are the kept ones, else moved to them (None when it does not apply)."""
        clamp = np.asarray(clamp, dtype=np.int64)
        if not self._regauges(layout, clamp, tissue):
            return kept(clamp)
        groups = self._groups(tissue, layout.b, planar, clamp)
        base = None if groups is None else kept(self.clamp)
        return None if base is None else RegaugedChord(base, self.clamp, clamp, groups)

    def _regauges(self, layout, clamp: np.ndarray, tissue) -> bool:
        """True if the kept factor applies on ``layout`` with other pins than its own, of as many unknowns."""
        return not (self.layout is not layout or self.clamp is None or len(clamp) != len(self.clamp)
                    or np.array_equal(clamp, self.clamp) or layout.n_free != tissue.n_particles * layout.b)

    def _groups(self, tissue, b: int, planar: bool, clamp: np.ndarray) -> list | None:
        """Per component holding pins: its unknowns, rigid modes and pin positions (None: pins moved between
        components, or a component's pin count changed)."""
        _, label = tissue.components()
        old_comp, new_comp = label[self.clamp // b], label[clamp // b]
        moved = np.unique(label[np.setxor1d(self.clamp, clamp) // b])  # components whose pins changed
        groups = []
        for c in moved.tolist():
            members = np.flatnonzero(label == c)
            old_here, new_here = self.clamp[old_comp == c], clamp[new_comp == c]
            V = rigid_modes(tissue.positions[members], planar)
            k = V.shape[2]
            if len(old_here) != k or len(new_here) != k:
                return None  # a component gained or lost zero modes (e.g. a particle detached)
            rows = (members[:, None] * b + np.arange(b)).ravel()
            groups.append((rows, V.reshape(len(rows), k), np.searchsorted(rows, old_here),
                           np.searchsorted(rows, new_here)))
        return groups
