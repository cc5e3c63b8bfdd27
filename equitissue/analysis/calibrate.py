"""Microscopic parameters (k1, k2, k3) from measured tissue properties.

The paper's closing claim ("microscopic parameter values can be inferred
from tissue thickness, macroscopic elastic modulus ..."), made a tool: given
any subset of the 2D Young's modulus ``E2D``, the 2D Poisson's ratio
``nu2D`` and the thickness ``w``, find ``k1``, ``k2``, ``k3`` that reproduce
them on a sheet, by Newton's method on the exact sensitivities of the
equilibria (:func:`equitissue.analysis.sensitivity.equilibrium_sensitivity`,
through the moduli's ``sensitivities=``), not finite differences of whole
solves.

Structure used (paper section "Elastic parameters"): forces scale with
``k3`` (loads in units of ``F0 = k3 d0``), so ``E2D / k3``, ``nu2D`` and
``w`` depend only on the ratios ``k1/k3`` and ``k2/k3``; ``E2D/k3`` and
``nu2D`` do not depend on ``k2`` (planar deformation, no twist). Hence
``nu2D`` fixes ``k1/k3``, ``w`` fixes ``k2/k3`` (given ``k1/k3``), and
``E2D`` then fixes ``k3`` in closed form.

Conventions
-----------
Model units (``cell_size=None``): lengths in cell sizes (the sheet's length
unit; the paper's ~10 um), forces in any unit ``f``; ``E2D`` in ``f`` per
cell size, ``thickness`` in cell sizes. Returned ``k3`` is in ``f`` per cell
size and ``k1``, ``k2`` in ``f`` x cell size (torques); ``F0 = k3 d0`` in
``f`` (``d0`` the mean rest length of the sheet, in cell sizes). Without an
``E2D`` target, ``k3 = 1`` (the paper's choice of force unit).

Physical units (``cell_size`` in metres): ``E2D`` in N/m, or the 3D modulus
``E`` in Pa with ``E2D = E w`` (the paper's ``E = E2D / w``), ``thickness``
in metres. Returned ``k3`` in N/m, ``k1``, ``k2`` in N m, ``F0 = k3 d0`` in N
(the paper: ``F0 ~ E0 w0 d0 ~ 300 nN`` for ``E0 ~ 1 kPa``, ``w0 ~ 30 um``,
``d0 ~ 10 um``).

Measured quantities are those of :mod:`equitissue.analysis` (uniaxial
``E2D``, ``nu2D`` with the loaded-stripe gauge over ``0 < F/F0 <= 3.2``: the
paper's secant values; ``w = sqrt(12 EI / (E2D W))`` from small-deflection
plate bending).

How well the answer is known
----------------------------
A random sheet is one sample of a disordered network: at the calibrated
ratios the measured ``nu2D``, ``w`` and ``E2D / k3`` differ from sheet to
sheet. :func:`calibrate` measures them on further sheets of the same size
(``spread_sheets``, default 4 more seeds) and maps each sheet's deviation to
the parameters through the exact sensitivities at the solution (first order,
``d log p = -J^-1 d(residuals)``, ``J`` the Jacobian of the residuals
``(nu2D, log w)`` with respect to ``log(k1/k3), log(k2/k3)``; ``log k3``
follows from ``log(E2D/k3)``). The standard deviation over the sheets of
each ``log p`` is reported as a factor (``Calibration.uncertainty``: the
parameter is known to ``x/ exp(std)``), with the 2-norm condition number of
``J`` and its inverse (``gain``: change of ``log p`` per unit change of a target).
A parameter whose factor exceeds ``max_factor`` is flagged
(``Calibration.identifiable``) and a :class:`CalibrationWarning` is issued.
nu2D flattens towards its ``k1 -> 0`` limit (about 0.31), so ``k1/k3`` from
``nu2D`` is poorly determined for ``k1/k3 <~ 0.03``; the numbers measured at
N = 400 are in ``studies/RESULTS.md`` ("Calibration").
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..build import random_sheet
from ..errors import EquitissueError
from . import moduli

__all__ = ["Calibration", "CalibrationError", "CalibrationWarning", "calibrate"]


class CalibrationError(EquitissueError, ValueError):
    """A target is outside what the model reaches on this sheet, or the inputs are inconsistent."""


class CalibrationWarning(UserWarning):
    """A calibrated parameter is not determined to better than the requested factor between sheets."""


@dataclass
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    k1, k2, k3 : float or None
        Bend, twist, stretch stiffness in the units of ``units`` (see the
        module docstring); None for ``k1, k2, k3`` in physical units without
        an ``E2D`` (or ``E``) target.
    k1_over_k3, k2_over_k3 : float
        The ratios, in cell size^2.
    requested, achieved : dict
        Targets as given (after unit conversion: ``E2D``, ``nu2D``,
        ``thickness``) and the values measured on the sheet at the result
        (also ``EI`` and ``E2D_over_k3``), same units.
    free : tuple of str
        Which ratios were solved for (the others were fixed).
    F0 : float or None
        Force unit ``k3 d0``.
    converged : bool
        Whether every residual fell within ``tol``.
    iterations : int
        Newton iterations taken.
    history : list of dict
        Ratios and residuals per Newton iteration.
    message : str
        One sentence: converged or not, what was solved for, the sheet size.
    units : {"model", "SI"}
        Unit system of the values (module docstring).
    sheet : dict
        ``n_particles``, ``n_links``, ``d0`` of the calibration sheet.
    uncertainty : dict
        Per inferred parameter (``k1_over_k3``, ``k2_over_k3``, ``k3``,
        ``k1``, ``k2``): the factor ``exp(std log p)`` over the sheets of
        ``spread`` (1.5 means known to about x/ 1.5); empty without spread
        sheets.
    identifiable : dict
        Per inferred parameter: whether its factor is at most ``max_factor``.
    condition : float
        2-norm condition number of the Jacobian of the residuals
        ``(nu2D, log w)`` with respect to the log ratios (1 for one free
        ratio; ``nan`` when nothing is solved for).
    gain : dict
        ``{parameter: {target: d log p / d target}}``, first order at the
        solution (targets: ``nu2D`` absolute, ``thickness`` as ``log w``,
        ``E2D`` as ``log E2D``); for the ratios this is the inverse of the
        Jacobian.
    spread : dict
        ``sheets`` (number used, the calibration sheet included), ``seeds``
        and the standard deviation over them of ``nu2D``, ``thickness``
        (relative) and ``E2D_over_k3`` (relative) at the calibrated ratios.
    warnings : list of str
        The identifiability warnings issued.
    """

    k1: float | None
    k2: float | None
    k3: float | None
    k1_over_k3: float
    k2_over_k3: float
    requested: dict
    achieved: dict
    free: tuple
    F0: float | None
    converged: bool
    iterations: int
    history: list = field(default_factory=list)
    message: str = ""
    units: str = "model"
    sheet: dict = field(default_factory=dict)
    uncertainty: dict = field(default_factory=dict)
    identifiable: dict = field(default_factory=dict)
    condition: float = float("nan")
    gain: dict = field(default_factory=dict)
    spread: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def identified(self) -> bool:
        """Whether every inferred parameter is within its ``max_factor`` (True without spread sheets)."""
        return all(self.identifiable.values())

    def table(self) -> str:
        """Requested beside achieved values, then the parameters.

        Returns
        -------
        str
            A plain-text table (one quantity per line, with its unit), the
            ratios ``k1/k3``, ``k2/k3`` and the message.
        """
        unit = _UNITS[self.units]
        lines = [f"{'quantity':<10} {'requested':>12} {'achieved':>12}  unit"]
        for key in ("E2D", "nu2D", "thickness"):
            req = self.requested.get(key)
            lines.append(f"{key:<10} {'-' if req is None else f'{req:.6g}':>12} {self.achieved[key]:>12.6g}  "
                         f"{unit[key]}")
        for key in ("k1", "k2", "k3", "F0"):
            v = getattr(self, key)
            factor = self.uncertainty.get(key if key != "F0" else "k3")
            text = "-" if v is None else _significant(v, factor)
            note = "" if factor is None else f"  (x/ {factor:.3g} between sheets)"
            lines.append(f"{key:<10} {'':>12} {text:>12}  {unit[key]}{note}")
        ratios = []
        for key, label in (("k1_over_k3", "k1/k3"), ("k2_over_k3", "k2/k3")):
            factor = self.uncertainty.get(key)
            ratios.append(f"{label} = {_significant(getattr(self, key), factor)}"
                          + ("" if factor is None else f" (x/ {factor:.3g})"))
        lines.append(f"{', '.join(ratios)} (cell size^2); condition number {self.condition:.3g}; {self.message}")
        lines.extend(f"warning: {w}" for w in self.warnings)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def _significant(value: float, factor: float | None) -> str:
    """``value`` with as many significant figures as its uncertainty factor supports (6 without one)."""
    if factor is None or not np.isfinite(factor):
        return f"{value:.6g}"
    rel = max(factor - 1.0, 1e-6)
    digits = int(np.clip(math.ceil(-math.log10(rel)) + 1, 1, 6))
    return f"{value:.{digits}g}"


_UNITS = {
    "model": dict(E2D="f / cell", nu2D="", thickness="cells", k1="f cell", k2="f cell", k3="f / cell", F0="f"),
    "SI": dict(E2D="N/m", nu2D="", thickness="m", k1="N m", k2="N m", k3="N/m", F0="N"),
}


@dataclass
class _Point:
    """Measurements at one pair of ratios (k3 = 1), with derivatives w.r.t. the ratios."""

    E2D: float
    nu2D: float
    EI: float | None
    width: float
    d: dict

    @property
    def thickness(self) -> float:
        return moduli.effective_thickness(self.EI, self.E2D, self.width)


def _evaluate(sheet, r1: float, r2: float, need_bending: bool, free: tuple) -> _Point:
    t = sheet.copy()
    t.k1 = np.full(t.n_links, r1)
    t.k2 = np.full(t.n_links, r2)
    t.k3 = np.ones(t.n_links)
    u = moduli.uniaxial_moduli(t, sensitivities=("k1",) if "k1" in free else ())
    d = {k: v for k, v in u.items() if k.startswith("d")}
    EI, width = None, 0.0
    if need_bending:
        b = moduli.bending_modulus(t, sensitivities=free)
        EI, width = b["EI"], b["width"]
        d.update({k: v for k, v in b.items() if k.startswith("dEI")})
    return _Point(u["E2D"], u["nu2D"], EI, width, d)


def _residuals(pt: _Point, targets: dict, free: tuple, r: dict) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (nu2D absolute, log thickness) and their Jacobian w.r.t. log ratios."""
    res, jac = [], []
    if "nu2D" in targets:
        res.append(pt.nu2D - targets["nu2D"])
        jac.append([r["k1"] * pt.d.get("dnu2D_dk1", 0.0) if name == "k1" else 0.0 for name in free])
    if "thickness" in targets:
        res.append(np.log(pt.thickness / targets["thickness"]))
        row = []
        for name in free:
            dlog = pt.d[f"dEI_d{name}"] / pt.EI - (pt.d.get("dE2D_dk1", 0.0) / pt.E2D if name == "k1" else 0.0)
            row.append(0.5 * r[name] * dlog)
        jac.append(row)
    return np.array(res), np.array(jac)


def _targets(E2D, nu2D, thickness, E, cell_size) -> tuple[dict, str]:
    """Targets in model units (E2D per cell size, thickness in cells) and the unit system."""
    units = "model" if cell_size is None else "SI"
    if E is not None:
        if cell_size is None:
            raise CalibrationError("E (3D modulus, Pa) needs physical units: pass cell_size (m)")
        if E2D is not None:
            raise CalibrationError("give E2D or E, not both")
        if thickness is None:
            raise CalibrationError("E (3D modulus) needs thickness: E2D = E * thickness")
        E2D = E * thickness
    if E2D is None and nu2D is None and thickness is None:
        raise CalibrationError("give at least one target: E2D (or E), nu2D, thickness")
    if E2D is not None and not E2D > 0:
        raise CalibrationError(f"E2D must be positive, got {E2D}")
    if nu2D is not None and not -1 < nu2D < 1:
        raise CalibrationError(f"nu2D must lie in (-1, 1) for a stable 2D solid, got {nu2D}")
    if thickness is not None and not thickness > 0:
        raise CalibrationError(f"thickness must be positive, got {thickness}")
    model = {}
    if nu2D is not None:
        model["nu2D"] = float(nu2D)
    if thickness is not None:
        model["thickness"] = float(thickness) / (1.0 if cell_size is None else cell_size)
    return model, units, E2D


def calibrate(E2D: float | None = None, nu2D: float | None = None, thickness: float | None = None, *,
              E: float | None = None, cell_size: float | None = None, sheet=None, n: int = 400, seed: int = 0,
              k1_over_k3: float = 0.01, k2_over_k3: float | None = None, bounds: tuple[float, float] = (1e-4, 1e3),
              tol: float = 1e-4, max_iter: int = 30, spread_sheets: int | Sequence = 4,
              max_factor: float = 1.5) -> Calibration:
    """Find ``k1``, ``k2``, ``k3`` reproducing measured tissue properties.

    Parameters
    ----------
    E2D : float, optional
        2D Young's modulus (model: force per cell size; SI: N/m).
    nu2D : float, optional
        2D Poisson's ratio; fixes ``k1/k3`` (it falls monotonically from
        about 0.31 as ``k1/k3 -> 0`` to about -0.97 at ``k1/k3 = 100``).
    thickness : float, optional
        Effective thickness ``w`` (model: cell sizes; SI: m); fixes ``k2/k3``.
    E : float, optional
        3D Young's modulus in Pa (SI only, with ``thickness``): ``E2D = E w``.
    cell_size : float, optional
        Length unit in metres (switches to SI units); the paper's ~10 um.
    sheet : Tissue, optional
        Sheet to calibrate on (its stiffnesses are replaced); default
        ``random_sheet(n, seed)``. How much the result varies between seeds
        depends on the target; measured at N = 400 over 10 seeds
        (``studies/calibration_seeds.py``, std of log p): ``k3`` from
        ``E2D`` 2.3%; ``k2/k3`` from the thickness 4% (k1/k3 = 0.01);
        ``k1/k3`` from ``nu2D`` 4% at nu2D = 0 (k1/k3 = 0.65), 19% at
        0.25 (k1/k3 = 0.09), a factor 1.5 at 0.28 (k1/k3 = 0.04) and 1.9 at
        0.30 (k1/k3 = 0.02, where 2 of 10 sheets cannot reach the target at
        all). ``Calibration.uncertainty`` estimates it for the case at hand.
    n : int, default 400
        Particles of the default sheet.
    seed : int, default 0
        Seed of the default sheet.
    k1_over_k3 : float
        ``k1/k3`` when ``nu2D`` is not a target (default 0.01, the paper's
        example; the paper restricts to ``k1 < k3``).
    k2_over_k3 : float, optional
        ``k2/k3`` when ``thickness`` is not a target (default: equal to ``k1/k3``).
    bounds : (float, float)
        Range searched for ``k1/k3`` and ``k2/k3``.
    tol : float
        On ``|nu2D - target|`` and on the relative thickness error.
    max_iter : int, default 30
        Most Newton iterations on the ratios.
    spread_sheets : int or sequence of Tissue, default 4
        Further sheets on which the targets are measured at the solution to
        estimate the seed-to-seed uncertainty (module docstring): a number of
        random sheets of the same size (seeds ``seed + 1, ...``), or the
        sheets themselves; 0 skips the estimate.
    max_factor : float, default 1.5
        A parameter known only to worse than ``x/ max_factor`` is flagged
        not identifiable (``Calibration.identifiable``) with a
        :class:`CalibrationWarning`.

    Returns
    -------
    Calibration
        ``k1``, ``k2`` (torques: ``k3`` times cell size^2) and ``k3`` (force
        per length), the achieved values, the convergence record and the
        uncertainty; check ``converged`` (the equations were solved) and
        ``identified`` (the answer is determined to ``max_factor``).

    Warns
    -----
    CalibrationWarning
        A parameter is not identifiable to better than ``max_factor``.

    Raises
    ------
    CalibrationError
        Inconsistent inputs, or a target outside what the model reaches on
        this sheet within ``bounds`` (the message gives the reachable range).
    """
    targets, units, E2D_target = _targets(E2D, nu2D, thickness, E, cell_size)
    free = tuple(name for name, key in (("k1", "nu2D"), ("k2", "thickness")) if key in targets)
    sheet = random_sheet(n, seed=seed) if sheet is None else sheet
    if "nu2D" in targets:
        _check_nu_range(sheet, targets["nu2D"], bounds)
    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    r = {"k1": float(k1_over_k3), "k2": float(k2_over_k3 if k2_over_k3 is not None else k1_over_k3)}
    if "k1" in free:
        r["k1"] = 0.1
    history, converged, at_bound = [], not free, {}
    it = 0
    pt = _evaluate(sheet, r["k1"], r["k2"], "thickness" in targets, free)
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        if not free:
            break
        res, jac = _residuals(pt, targets, free, r)
        history.append(dict(k1_over_k3=r["k1"], k2_over_k3=r["k2"], residuals=res.tolist()))
        if np.all(np.abs(res) <= tol):
            converged = True
            break
        step = -np.linalg.solve(jac, res) if np.all(np.isfinite(jac)) and abs(np.linalg.det(jac)) > 0 else None
        if step is None:
            raise CalibrationError(f"calibration Jacobian singular at k1/k3 = {r['k1']:.3g}, k2/k3 = {r['k2']:.3g}")
        step = step * min(1.0, 1.5 / np.abs(step).max())
        for name, s in zip(free, step, strict=True):
            u = np.log(r[name]) + s
            pinned = (u < lo and s < 0) or (u > hi and s > 0)
            at_bound[name] = at_bound.get(name, 0) + 1 if pinned else 0
            r[name] = float(np.exp(np.clip(u, lo, hi)))
        stuck = [name for name, count in at_bound.items() if count >= 3]
        if stuck:
            _unreachable(sheet, stuck[0], targets, r, bounds)
        pt = _evaluate(sheet, r["k1"], r["k2"], "thickness" in targets, free)
    if "thickness" not in targets:
        pt_b = _evaluate(sheet, r["k1"], r["k2"], True, ())
        pt.EI, pt.width = pt_b.EI, pt_b.width
    result = _result(sheet, pt, r, targets, E2D_target, free, units, cell_size, converged, it, history, tol)
    others = _spread_sheets(spread_sheets, sheet, seed)
    _uncertainty(result, sheet, others, pt, r, targets, free, E2D_target is not None, max_factor)
    return result


def _spread_sheets(spec: int | Sequence, sheet, seed: int) -> list:
    """The further sheets of the uncertainty estimate (random sheets of the same size for an int)."""
    if isinstance(spec, int | np.integer):
        return [random_sheet(sheet.n_particles, seed=seed + j) for j in range(1, int(spec) + 1)]
    return list(spec)


def _quantities(pt: _Point, targets: dict, with_E2D: bool) -> np.ndarray:
    """The matched quantities on one sheet: nu2D, log w, log(E2D/k3) (those targeted)."""
    q = []
    if "nu2D" in targets:
        q.append(pt.nu2D)
    if "thickness" in targets:
        q.append(np.log(pt.thickness))
    if with_E2D:
        q.append(np.log(pt.E2D))
    return np.array(q)


def _parameter_map(pt: _Point, targets: dict, free: tuple, r: dict, with_E2D: bool) -> tuple[np.ndarray, list, list]:
    """Linear map from deviations of the quantities to deviations of the log parameters, its rows' names
    and the targets' names. Ratios: ``-J^-1``; ``log k3 = log E2D_target - log(E2D/k3)``."""
    names = [f"{n}_over_k3" for n in free] + (["k3"] if with_E2D else [])
    cols = [k for k in ("nu2D", "thickness") if k in targets] + (["E2D"] if with_E2D else [])
    G = np.zeros((len(names), len(cols)))
    nf = len(free)
    if nf:
        _, jac = _residuals(pt, targets, free, r)
        G[:nf, :nf] = -np.linalg.inv(jac)
    if with_E2D:
        dlogE = np.array([r["k1"] * pt.d.get("dE2D_dk1", 0.0) / pt.E2D if n == "k1" else 0.0 for n in free])
        G[nf, :] = -(dlogE @ G[:nf, :]) if nf else 0.0
        G[nf, -1] = -1.0
    return G, names, cols


def _uncertainty(result: Calibration, sheet, others: list, pt: _Point, r: dict, targets: dict, free: tuple,
                 with_E2D: bool, max_factor: float) -> None:
    """Fill ``uncertainty``, ``identifiable``, ``condition``, ``gain``, ``spread`` and ``warnings`` of ``result``."""
    if free:
        _, jac = _residuals(pt, targets, free, r)
        result.condition = float(np.linalg.cond(jac))
    G, names, cols = _parameter_map(pt, targets, free, r, with_E2D)
    tiny = 1e-12 * max(float(np.abs(G).max()), 1e-300) if G.size else 0.0
    result.gain = {n: {c: float(-G[i, j]) for j, c in enumerate(cols) if abs(G[i, j]) > tiny}
                   for i, n in enumerate(names)}
    if not others or not names:
        return
    need_bending = "thickness" in targets
    pts = [pt] + [_evaluate(o, r["k1"], r["k2"], need_bending, ()) for o in others]
    Q = np.array([_quantities(p, targets, with_E2D) for p in pts])
    dP = (Q - Q.mean(axis=0)) @ G.T
    std = dP.std(axis=0, ddof=1)
    logs = dict(zip(names, std, strict=True))
    if with_E2D:  # k1 = (k1/k3) k3: their log deviations add, per sheet
        for n in ("k1", "k2"):
            key = f"{n}_over_k3"
            i = names.index("k3")
            own = dP[:, names.index(key)] if key in names else 0.0
            logs[n] = float(np.std(own + dP[:, i], ddof=1))
    if not with_E2D and "k1_over_k3" in logs and result.k1 is not None:  # k3 fixed by the choice of unit
        logs["k1"] = logs["k1_over_k3"]
    if not with_E2D and "k2_over_k3" in logs and result.k2 is not None:
        logs["k2"] = logs["k2_over_k3"]
    result.uncertainty = {k: float(np.exp(v)) for k, v in logs.items()}
    result.identifiable = {k: v <= max_factor for k, v in result.uncertainty.items()}
    qstd = Q.std(axis=0, ddof=1)
    result.spread = dict(sheets=len(pts), **{f"std_{c}": float(v) for c, v in zip(cols, qstd, strict=True)})
    for k, ok in result.identifiable.items():
        if not ok:
            result.warnings.append(_warning_text(k, result, cols, qstd, max_factor))
    for w in result.warnings:
        warnings.warn(w, CalibrationWarning, stacklevel=3)
    if result.warnings:
        result.message += f"; NOT identifiable to x/ {max_factor:g}: " + \
            ", ".join(k for k, ok in result.identifiable.items() if not ok)


def _warning_text(key: str, result: Calibration, cols: list, qstd: np.ndarray, max_factor: float) -> str:
    """One sentence: which parameter, how uncertain, from which target's spread."""
    spread = ", ".join(f"{c} {v:.3g}" + ("" if c == "nu2D" else " (relative)") for c, v in zip(cols, qstd, strict=True))
    value = getattr(result, key)
    return (f"{key} = {value:.3g} is determined only to a factor {result.uncertainty[key]:.3g} "
            f"(> {max_factor:g}) between sheets of N = {result.sheet['n_particles']}: the targets' seed-to-seed "
            f"spread at the solution is {spread}, and d log p / d target is "
            f"{', '.join(f'{c}: {g:.3g}' for c, g in result.gain.get(key, {}).items()) or 'via k3'}; "
            "use a larger sheet or a target that depends more strongly on this parameter")


def _check_nu_range(sheet, target: float, bounds) -> None:
    """nu2D falls monotonically with k1/k3 (Fig. 2b): check the target lies between its values at the bounds."""
    ends = [_evaluate(sheet, b, b, False, ()).nu2D for b in bounds]
    if not min(ends) <= target <= max(ends):
        raise CalibrationError(
            f"nu2D = {target:.4g} is outside what the model reaches on this sheet: [{min(ends):.4f}, "
            f"{max(ends):.4f}] for k1/k3 in [{bounds[0]:g}, {bounds[1]:g}] (nu2D -> {ends[0]:.4f} as k1/k3 -> 0)")


def _unreachable(sheet, name: str, targets: dict, r: dict, bounds) -> None:
    """Raise with the range the model reaches for the target that ``name`` controls."""
    key = "nu2D" if name == "k1" else "thickness"
    ends = []
    for b in bounds:
        rr = dict(r, **{name: b})
        pt = _evaluate(sheet, rr["k1"], rr["k2"], key == "thickness", ())
        ends.append(pt.nu2D if key == "nu2D" else pt.thickness)
    lo, hi = min(ends), max(ends)
    where = "" if key == "nu2D" else f" at k1/k3 = {r['k1']:.3g}"
    limit = (f"; nu2D -> {ends[0]:.4f} as k1/k3 -> 0 (k1/k3 = {bounds[0]:g})" if key == "nu2D" else
             "; w saturates as k2 grows (EI ~ k1 when k2 >> k1): a larger k1/k3 (smaller nu2D) reaches thicker sheets")
    raise CalibrationError(
        f"{key} = {targets[key]:.4g} is outside what the model reaches on this sheet{where}: "
        f"[{lo:.4g}, {hi:.4g}] for {name}/k3 in [{bounds[0]:g}, {bounds[1]:g}]{limit}")


def _result(sheet, pt: _Point, r: dict, targets: dict, E2D_target, free, units, cell_size, converged, it,
            history, tol) -> Calibration:
    cs = 1.0 if cell_size is None else float(cell_size)
    d0 = float(np.mean(sheet.rest_length))
    if E2D_target is not None:
        k3 = float(E2D_target) / pt.E2D  # E2D scales with k3 at fixed ratios
    else:
        k3 = 1.0 if units == "model" else None
    k1 = None if k3 is None else r["k1"] * k3 * cs**2
    k2 = None if k3 is None else r["k2"] * k3 * cs**2
    requested = {"E2D": E2D_target, "nu2D": targets.get("nu2D"),
                 "thickness": None if "thickness" not in targets else targets["thickness"] * cs}
    achieved = {"E2D": pt.E2D * (1.0 if k3 is None else k3), "E2D_over_k3": pt.E2D, "nu2D": pt.nu2D,
                "thickness": pt.thickness * cs, "EI": pt.EI * (1.0 if k3 is None else k3) * cs**2}
    if units == "SI" and k3 is None:
        achieved["E2D"] = float("nan")
    message = ("converged" if converged else f"NOT converged after {it} iterations (tol {tol:g})") + \
        f"; solved for {', '.join(f'{n}/k3' for n in free) or 'nothing'}; sheet N = {sheet.n_particles}"
    return Calibration(k1=k1, k2=k2, k3=k3, k1_over_k3=r["k1"], k2_over_k3=r["k2"], requested=requested,
                       achieved=achieved, free=free, F0=None if k3 is None else k3 * d0 * cs, converged=converged,
                       iterations=len(history), history=history, message=message, units=units,
                       sheet=dict(n_particles=sheet.n_particles, n_links=sheet.n_links, d0=d0))
