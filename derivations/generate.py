"""Render and write the generated files (kernels and the derivation document)."""

from __future__ import annotations

from pathlib import Path

from . import codegen, document, model

ROOT = Path(__file__).resolve().parents[1]

SPATIAL_DOC = """Spatial link kernels: energy, gradient and Hessian of one link term, vectorised.

Variables: the link vector ``d = r_B - r_A`` and the spatial rotation increments
``theta_A``, ``theta_B`` (``R <- exp([theta]x) R``), derivatives at ``theta = 0``.
Gradient order: bend ``(d, theta_A, theta_B)`` (9), stretch ``d`` (3), twist
``(theta_A, theta_B)`` (6).  Forces/torques: ``F_A = g_d``, ``F_B = -g_d``,
``M_A = -g_theta_A``, ``M_B = -g_theta_B``.  See ``derivations/README.md``.
"""

PLANAR_DOC = """Planar link kernels (z = 0, in-plane t, rotations about e_z), vectorised.

Variables: ``(d_x, d_y, theta_A, theta_B)`` for bend, ``(d_x, d_y)`` for stretch, with
``theta`` the rotation angle about ``e_z``.  Twist drops out for ``n = +-e_z``.  These
equal the spatial kernels restricted to rows/columns ``(0, 1, 5, 8)`` of bend.  See
``derivations/README.md``.
"""

INIT_DOC = '''"""Generated numpy kernels of the link energy (bend, twist, stretch).

Every function takes per-link arrays (L links, float64) and returns freshly
allocated float64 arrays: ``*_e`` -> ``E`` (L,); ``*_eg`` -> ``(E, g)``;
``*_egh`` -> ``(E, g, H)`` with ``g`` (L, n) and ``H`` (L, n, n) symmetric.

Conventions (lab frame): ``d = r_B - r_A``, ``u = d/|d|``; rotations are spatial
increments ``R <- exp([theta]x) R`` and derivatives are taken at ``theta = 0`` (true
Hessians: the second-order term of the exponential map is included).

* ``spatial.stretch_*(d, ell, k3)``: E = k3/2 (|d| - ell)^2, variables d (3).
* ``spatial.bend_*(d, tA, tB, k1)``: E = k1 (2 - tA.u + tB.u), variables
  (d, theta_A, theta_B) (9).
* ``spatial.twist_*(nA, nB, k2)``: E = k2 (1 - nA.nB), variables
  (theta_A, theta_B) (6).
* ``planar.stretch_*(d, ell, k3)``, ``planar.bend_*(d, tA, tB, k1)``: 2-vectors,
  variables (d_x, d_y) and (d_x, d_y, theta_A, theta_B), theta about e_z.

Gradients are dE/d(variables): forces and torques are F_A = g_d = -F_B,
M_A = -g_theta_A, M_B = -g_theta_B (paper eqs MA, MB, Fpara, torq_balance).
With x = (r_A, theta_A, r_B, theta_B) the 12-vector gradient and 12x12 Hessian
are T^T g and T^T H T, T = [[-I, 0, I, 0], [0, I, 0, 0], [0, 0, 0, I]].
Derivations, proofs and formulas: ``derivations/README.md``.
"""
'''


def render() -> dict[str, str]:
    """Generated file texts, keyed by path relative to the repository root."""
    spatial = [f() for f in model.SPATIAL]
    planar = [f() for f in model.PLANAR]
    init = codegen.header("Kernel package: conventions.") + "\n" + INIT_DOC
    init += "\nfrom . import planar, spatial\n\n__all__ = [\"planar\", \"spatial\"]\n"
    return {
        "equitissue/mechanics/kernels/__init__.py": init,
        "equitissue/mechanics/kernels/spatial.py": codegen.module_source("spatial", spatial, SPATIAL_DOC),
        "equitissue/mechanics/kernels/planar.py": codegen.module_source("planar", planar, PLANAR_DOC),
        "derivations/README.md": document.render(),
    }


def write(root: Path = ROOT) -> list[Path]:
    """Write the rendered files under ``root``; returns the paths written."""
    out = []
    for rel, text in render().items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        out.append(path)
    return out
