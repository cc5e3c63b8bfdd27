"""Text of the derivation document ``derivations/README.md`` (generated)."""

from __future__ import annotations

from . import codegen, proofs

_INTRO = r"""# Derivations: link energy, forces, torques, Hessians

<!-- GENERATED FILE - DO NOT EDIT BY HAND. Regenerate with `{command}`
     (sources: derivations/document.py, model.py, proofs.py). -->

This package derives, with sympy, the energy formulation of the link model of Czirok &
Isai (the paper is `shared/seed/000_a429c5ce87f2c375.txt`; equation labels such as
`MA`, `Fperp1` are the paper's `\label`s), proves that it reproduces the paper's forces
and torques, and prints the vectorised numpy kernels in `equitissue/mechanics/kernels/`.

Run from the repository root (with the project's virtualenv):

    {command}

This runs every proof below (each an exact assertion that an expression is zero; a
failure aborts before anything is written), then rewrites `equitissue/mechanics/kernels/*.py` and
this file.  Output is deterministic: a second run gives byte-identical files.
`derivations.generate.render()` returns the texts (a dict path -> text, paths relative
to the repository root) without writing; `tests/test_derivations.py` compares them with
the committed files.  The generated files must not be edited by hand.

Modules: `model.py` (symbols, energies, the closed-form kernel expressions),
`proofs.py` (the proofs), `codegen.py` (sympy -> numpy printer, `cse`),
`document.py` (this text), `generate.py` (`render()`, `write()`).

## 1. Conventions

* All vectors are in the lab frame.  Link from particle $A$ to $B$:
  $d = r_B - r_A$, $r = |d|$, $u = d/r$, $P = I - u u^\mathsf{T}$ (projector normal to
  the link).  $t_A, t_B$ preferred directions, $n_A, n_B$ normals (lab frame,
  $t_A = R_A t^0_A$ etc.), $\ell$ rest length, $k_1, k_2, k_3$ bend, twist, stretch
  stiffnesses.
* Rotations are spatial (left) increments, $R \leftarrow \exp([\theta]_\times) R$, so
  a body-fixed vector moves as $v(\theta) = \exp([\theta]_\times) v =
  v + \theta\times v + \tfrac12\theta\times(\theta\times v) + O(\theta^3)$.
  Gradients and Hessians in $\theta$ are taken at $\theta = 0$ and are the true
  derivatives of $\theta \mapsto E(\exp([\theta]_\times)R)$ (the second-order term is
  kept, proof `expmap`).
* $[a]_\times$ is the matrix with $[a]_\times b = a\times b$.
* Spatial kernel variables: $(d, \theta_A, \theta_B)$, in this order (9 for bend,
  3 for stretch in $d$ only, 6 for twist in $(\theta_A, \theta_B)$ only).  Planar
  kernels: $(d_x, d_y, \theta_A, \theta_B)$ with $\theta$ the rotation angle about
  $e_z$ (bend), $(d_x, d_y)$ (stretch).
* The kernels are exact derivatives of the energies below for any vectors
  $t, n$; unit length of $t, n$ is a property of the model's state, not an
  assumption of the formulas.  Only $d \ne 0$ is required.
* Generated signatures (per-link arrays, L links):
  `spatial.stretch_e/eg/egh(d, ell, k3)`, `spatial.bend_e/eg/egh(d, tA, tB, k1)`,
  `spatial.twist_e/eg/egh(nA, nB, k2)`, `planar.stretch_e/eg/egh(d, ell, k3)`,
  `planar.bend_e/eg/egh(d, tA, tB, k1)`; `_e` returns `E`, `_eg` returns `(E, g)`,
  `_egh` returns `(E, g, H)` with shapes `(L,)`, `(L, n)`, `(L, n, n)`.

## 2. The model

Energy of one link:

$$E = \underbrace{k_1 (2 - t_A\cdot u + t_B\cdot u)}_{E_\mathrm{bend}}
    + \underbrace{k_2 (1 - n_A\cdot n_B)}_{E_\mathrm{twist}}
    + \underbrace{\tfrac{k_3}{2}(r - \ell)^2}_{E_\mathrm{stretch}} .$$

Paper-form torques and forces (eqs `MA`, `MB`, `Fpara`, `torq_balance`), coordinate-free:

$$M_A = k_1\, t_A\times u + k_2\, n_A\times n_B,\qquad
  M_B = -k_1\, t_B\times u + k_2\, n_B\times n_A,$$
$$F_A = k_3 (r - \ell)\, u - \frac{u\times(M_A + M_B)}{r},\qquad F_B = -F_A .$$

Result (proofs `forces_torques`, `balance`): $F_A = -\partial E/\partial r_A$,
$F_B = -\partial E/\partial r_B$, $M_A = -\partial E/\partial\theta_A$,
$M_B = -\partial E/\partial\theta_B$, identically, for arbitrary $t$ and $n$ (in
particular $n_A$ need not be perpendicular to $u$).  The twist torques cancel in the
sum, $M_A + M_B = k_1 (t_A - t_B)\times u \perp u$, and the link is in force and torque
balance identically.  So mechanical equilibrium of the tissue is a stationary point of
the total energy and the stiffness matrix is its (symmetric) Hessian.

## 3. Kernel formulas

Gradients are $g = \partial E/\partial(\text{variables})$ (so forces and torques are
$-g$; with $d = r_B - r_A$: $F_A = +g_d$, $F_B = -g_d$, $M_A = -g_{\theta_A}$,
$M_B = -g_{\theta_B}$).  These are the closed forms printed into the kernels; proofs
`kernel_gradient` and `kernel_hessian` show they equal plain sympy differentiation of
the Cartesian energy (every Hessian entry differentiated separately).

**Stretch** ($x = r - \ell$, $q = k_3 x / r$):
$$E = \tfrac{k_3}{2}x^2,\quad g_d = k_3 x\, u,\quad
  H_{dd} = k_3\big(u u^\mathsf{T} + \tfrac{x}{r} P\big) = q I + (k_3 - q)\, u u^\mathsf{T}.$$

**Bend** ($a = t_A - t_B$, $p_A = t_A\cdot u$, $p_B = t_B\cdot u$, $s = a\cdot u$,
$w = P a = a - s u$, $m_A = t_A\times u$, $m_B = t_B\times u$):
$$E = k_1 (2 - s),\quad g_d = -\frac{k_1}{r} w,\quad g_{\theta_A} = -k_1 m_A,\quad
  g_{\theta_B} = k_1 m_B,$$
$$H_{dd} = \frac{k_1}{r^2}\big(s P + u w^\mathsf{T} + w u^\mathsf{T}\big),\quad
  H_{d\theta_A} = \frac{k_1}{r} P [t_A]_\times = \frac{k_1}{r}\big([t_A]_\times + u m_A^\mathsf{T}\big),\quad
  H_{d\theta_B} = -\frac{k_1}{r}\big([t_B]_\times + u m_B^\mathsf{T}\big),$$
$$H_{\theta_A\theta_A} = -k_1\big(\tfrac12(u t_A^\mathsf{T} + t_A u^\mathsf{T}) - p_A I\big),\quad
  H_{\theta_B\theta_B} = k_1\big(\tfrac12(u t_B^\mathsf{T} + t_B u^\mathsf{T}) - p_B I\big),\quad
  H_{\theta_A\theta_B} = 0 .$$

**Twist** ($c = n_A\cdot n_B$, $m = n_A\times n_B$):
$$E = k_2(1 - c),\quad g_{\theta_A} = -k_2 m,\quad g_{\theta_B} = k_2 m,$$
$$H_{\theta_A\theta_A} = H_{\theta_B\theta_B}
  = -k_2\big(\tfrac12(n_B n_A^\mathsf{T} + n_A n_B^\mathsf{T}) - c I\big),\quad
  H_{\theta_A\theta_B} = -k_2\big(c I - n_B n_A^\mathsf{T}\big) = H_{\theta_B\theta_A}^\mathsf{T}.$$

The $\theta\theta$ blocks come from the second-order term of the exponential map:
$\partial^2 (a\cdot v(\theta))/\partial\theta^2 = \tfrac12(a v^\mathsf{T} + v a^\mathsf{T})
- (a\cdot v) I$.  Dropping it would give a matrix that is not the Hessian.

**Planar** (particles in $z = 0$, $t$ in-plane, rotations about $e_z$ only,
$v(\theta) = $ rotation of $v$ by $\theta$; $J v = e_z\times v = (-v_y, v_x)$,
$m_A = (t_A\times u)_z$, $m_B = (t_B\times u)_z$, other symbols as above in 2D):
$$E_\mathrm{bend} = k_1(2 - s),\quad g_d = -\frac{k_1}{r} w,\quad g_{\theta_A} = -k_1 m_A,\quad
  g_{\theta_B} = k_1 m_B,$$
$$H_{dd} = \frac{k_1}{r^2}\big(s P + u w^\mathsf{T} + w u^\mathsf{T}\big),\quad
  H_{d\theta_A} = -\frac{k_1}{r}(J t_A - m_A u),\quad
  H_{d\theta_B} = \frac{k_1}{r}(J t_B - m_B u),\quad
  H_{\theta_A\theta_A} = k_1 p_A,\quad H_{\theta_B\theta_B} = -k_1 p_B,\quad
  H_{\theta_A\theta_B} = 0,$$
and the stretch kernel is the spatial one in 2D.  With $n_A, n_B = \pm e_z$ a rotation
about $e_z$ leaves the normals fixed, so $E_\mathrm{twist}$ is the constant $0$ or
$2k_2$ and drops out of the planar problem (proof `planar`, which also checks that the
planar kernels are the spatial ones restricted to rows/columns
$(d_x, d_y, \theta_{A,z}, \theta_{B,z})$ = spatial indices $(0, 1, 5, 8)$).

## 4. From 9 to 12 variables

The bend kernel is written in $(d, \theta_A, \theta_B)$.  With
$x_{12} = (r_A, \theta_A, r_B, \theta_B)$ and $(d, \theta_A, \theta_B) = T x_{12}$,

$$T = \begin{pmatrix} -I & 0 & I & 0\\ 0 & I & 0 & 0\\ 0 & 0 & 0 & I\end{pmatrix}
  \quad(9\times12),\qquad g_{12} = T^\mathsf{T} g_9,\qquad H_{12} = T^\mathsf{T} H_9 T .$$

Explicitly $g_{r_A} = -g_d$, $g_{r_B} = +g_d$, and the position blocks of $H_{12}$ are
$H_{r_A r_A} = H_{r_B r_B} = H_{dd}$, $H_{r_A r_B} = -H_{dd}$,
$H_{r_A\theta} = -H_{d\theta}$, $H_{r_B\theta} = +H_{d\theta}$; the $\theta\theta$
blocks are unchanged.  The same holds for the stretch kernel (its $\theta$ rows are
zero) and the twist kernel has no $d$ rows.  Proof `hessian_12` checks the mapping
against direct differentiation in $r_A, r_B$.

## 5. Hessian versus Jacobian of the torques

Differentiating the forces and torques with respect to finite rotations of the
particles (re-evaluating $-M$ after $t_A, n_A \leftarrow \exp([\phi]_\times)(t_A, n_A)$)
gives a matrix $K$ that is *not* the Hessian away from equilibrium:

$$K - H = \mathrm{blockdiag}\big(0,\ \tfrac12[M_A]_\times,\ \tfrac12[M_B]_\times\big)$$

(proof `torque_jacobian`).  The difference is antisymmetric, so $H$ is the symmetric
part of $K$, and the two agree wherever the link's torques vanish (for instance at the
stress-free state $t_A = u$, $t_B = -u$, $n_A = n_B$, $r = \ell$, where also $g = 0$,
proof `stress_free`).  Newton on the energy uses $H$.

## 6. The paper's component form and a sign slip

The paper decomposes $F_A = F^\parallel u + F^\perp n_A + F^{\perp\prime} n'_A$ with
$n'_A = n_A\times u$ (eq `Fcompos`), assuming $n_A\perp u$.  Then $(u, n_A, n'_A)$ is
orthonormal, $u\times n_A = -n'_A$ and $u\times n'_A = n_A$, so torque balance
$M_A + M_B = d\times F_A$ reads

$$M_A + M_B = |d|\big(F^{\perp\prime} n_A - F^\perp n'_A\big),$$

whereas the paper prints $|d|(F^\perp n'_A - F^{\perp\prime} n_A)$.  Hence

$$F^\perp = -\frac{(M_A + M_B)\cdot n'_A}{|d|},\qquad
  F^{\perp\prime} = +\frac{(M_A + M_B)\cdot n_A}{|d|},$$

**the opposite signs of the paper's eqs `Fperp1` and `Fperp2`**.  Checked
symbolically (proof `paper_components`, exact modulo $|u| = |n_A| = 1$,
$n_A\cdot u = 0$): the corrected component form equals the coordinate-free
$F_A = k_3(r-\ell)u - u\times(M_A+M_B)/r$ and satisfies torque balance; the printed
form reverses the whole perpendicular force and leaves a torque residual
$M_A + M_B + d\times F_B = 2(M_A + M_B) \ne 0$.  `Fpara` is correct.  The
coordinate-free form needs no $n_A\perp u$ and is what `equitissue` uses.

## 7. Proofs checked by `{command}`

Exact zero tests (no `simplify` heuristics):

* *modulo the norm*: Cartesian expressions contain $|d| = \sqrt{d\cdot d}$; powers
  $(d\cdot d)^{k/2}$ are replaced by $\rho^k$ ($\rho > 0$ a new symbol), the result is
  brought to one fraction and its numerator must have zero remainder modulo
  $\rho^2 - d\cdot d$ as a polynomial in $\rho$.  Kernel-form expressions enter with
  $u = d/\rho$, $r = \rho$, $1/r = 1/\rho$.
* *modulo unit constraints*: for identities that hold only on unit vectors
  ($|u| = 1$, $|n_A| = 1$, $n_A\cdot u = 0$) the normal form with respect to a
  Groebner basis of the constraint ideal must be zero.
"""

_OUTRO = r"""
## 8. Generated code

`python -m derivations` prints each kernel from the closed forms of section 3:
`r = sqrt(d.d)`, `ir = 1/r`, `u = d*ir` once per link, the named intermediates
($a, p_A, p_B, s, w, m_A, m_B, \ldots$), then sympy `cse` over $E$, $g$ and the upper
triangle of $H$ together; integer powers are printed as products.  Each public function
allocates fresh float64 outputs (`np.empty`, every entry written, both triangles of
$H$) and evaluates blocks of `CHUNK` links (a Python loop over blocks, not links) so
that the temporaries of a block stay in cache.  Scalar per-link parameters (`ell`,
`k1`, `k2`, `k3`) may also be given as plain numbers (broadcast to `(L,)`).
"""


def render() -> str:
    cmd = codegen.COMMAND
    text = _INTRO.replace("{command}", cmd)
    lines = []
    for p in proofs.PROOFS:
        lines.append(f"* **`{p.name}`** ({p.title}). {p.statement}")
    text += "\nThe proofs, in the order they run:\n\n" + "\n".join(lines) + "\n"
    text += _OUTRO
    return text
