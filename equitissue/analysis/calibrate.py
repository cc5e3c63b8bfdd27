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
``E2D``, ``nu2D`` with the loaded-stripe gauge over ``0 < F/F0 <= 3.2``;
``w = sqrt(12 EI / (E2D W))`` from small-deflection plate bending).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..build import random_sheet
from ..errors import EquitissueError
from . import moduli

__all__ = ["Calibration", "CalibrationError", "calibrate"]


class CalibrationError(EquitissueError, ValueError):
    """A target is outside what the model reaches on this sheet, or the inputs are inconsistent."""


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
            lines.append(f"{key:<10} {'':>12} {'-' if v is None else f'{v:.6g}':>12}  {unit[key]}")
        lines.append(f"k1/k3 = {self.k1_over_k3:.6g}, k2/k3 = {self.k2_over_k3:.6g} (cell size^2); "
                     f"{self.message}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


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
              tol: float = 1e-4, max_iter: int = 30) -> Calibration:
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
        ``random_sheet(n, seed)``. Results vary by about 1% between seeds at N = 400.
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

    Returns
    -------
    Calibration
        ``k1``, ``k2`` (torques: ``k3`` times cell size^2) and ``k3`` (force
        per length), the achieved values and the convergence record; check
        ``converged``.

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
    return _result(sheet, pt, r, targets, E2D_target, free, units, cell_size, converged, it, history, tol)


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
