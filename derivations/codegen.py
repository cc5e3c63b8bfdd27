"""Print the kernel-form expressions of :mod:`derivations.model` as numpy code.

Each generated function is vectorised over L links: every per-link quantity is a
(L,) float64 array and the code is a straight sequence of elementwise numpy
operations, with common subexpressions shared across E, g and H (sympy ``cse``).
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.str import StrPrinter

from . import model

COMMAND = "python -m derivations"
CHUNK = 2048


class NumpyPrinter(StrPrinter):
    """``StrPrinter`` that emits products instead of integer powers.

    ``x**2`` becomes ``(x*x)`` (always parenthesised, so it is safe in a
    denominator), ``x**(1/2)`` becomes ``np.sqrt(x)``; other powers are refused.
    """

    def _print_Pow(self, expr, rational=False):
        b, e = expr.base, expr.exp
        if e == sp.Rational(1, 2):
            return f"np.sqrt({self._print(b)})"
        if e.is_Integer and e >= 2:
            base = self.parenthesize(b, PRECEDENCE["Mul"], strict=False)
            return "(" + "*".join([base] * int(e)) + ")"
        if e == -1:
            return "1.0/" + self.parenthesize(b, PRECEDENCE["Pow"], strict=True)
        if e.is_Integer and e <= -2:
            return "1.0/" + self._print(sp.Pow(b, -e, evaluate=False))
        raise ValueError(f"refusing to print power {expr}")

    def _print_Rational(self, expr):
        return repr(float(expr.p) / float(expr.q))

    def _print_Float(self, expr):  # pragma: no cover - no floats are generated
        return repr(float(expr))


_PRINTER = NumpyPrinter({"order": "none"})


def pyexpr(e) -> str:
    return _PRINTER.doprint(sp.sympify(e))


def _length_defs(kernel: model.Kernel) -> list[tuple[sp.Symbol, sp.Expr]]:
    """``r = |d|``, ``ir = 1/r``, ``u = d*ir`` (only for kernels that take ``d``)."""
    names = [name for name, _ in kernel.inputs]
    if "d" not in names:
        return []
    d = dict(kernel.inputs)["d"]
    u = model.U3 if len(d) == 3 else model.U2
    out = [(model.R, sp.sqrt(sum(di * di for di in d))), (model.IR, 1 / model.R)]
    out += [(u[i], d[i] * model.IR) for i in range(len(d))]
    return out


def _needed(defs, exprs):
    """Defs needed (transitively) by ``exprs``, in their original order."""
    need = set()
    for e in exprs:
        need |= sp.sympify(e).free_symbols
    for sym, val in reversed(defs):
        if sym in need:
            need |= val.free_symbols
    return [(s, v) for s, v in defs if s in need], need


_DOC_ARGS = {
    ("spatial", "d"): "d : (L, 3) link vectors ``r_B - r_A``.",
    ("planar", "d"): "d : (L, 2) link vectors ``r_B - r_A`` in the plane.",
    ("spatial", "tA"): "tA : (L, 3) preferred direction at A (lab frame).",
    ("spatial", "tB"): "tB : (L, 3) preferred direction at B (lab frame).",
    ("planar", "tA"): "tA : (L, 2) in-plane preferred direction at A.",
    ("planar", "tB"): "tB : (L, 2) in-plane preferred direction at B.",
    ("spatial", "nA"): "nA : (L, 3) normal at A (lab frame).",
    ("spatial", "nB"): "nB : (L, 3) normal at B (lab frame).",
    ("spatial", "ell"): "ell : (L,) rest lengths.",
    ("planar", "ell"): "ell : (L,) rest lengths.",
    ("spatial", "k1"): "k1 : (L,) bending stiffness.",
    ("planar", "k1"): "k1 : (L,) bending stiffness.",
    ("spatial", "k2"): "k2 : (L,) twist stiffness.",
    ("spatial", "k3"): "k3 : (L,) stretch stiffness.",
    ("planar", "k3"): "k3 : (L,) stretch stiffness.",
}

_DOC_ENERGY = {
    "stretch": "E = k3/2 (|d| - ell)^2 (potential of eq Fpara)",
    "bend": "E = k1 (2 - t_A.u + t_B.u), u = d/|d| (potential of eqs Mbend, MA, MB)",
    "twist": "E = k2 (1 - n_A.n_B) (potential of eq Mtorque)",
}


def _docstring(kernel: model.Kernel, which: str) -> list[str]:
    n = kernel.n
    var = ", ".join(kernel.variables)
    lines = [f'"""{kernel.name.capitalize()} link energy{_which_title(which)}.', ""]
    lines.append(_DOC_ENERGY[kernel.name] + ".")
    lines.append("")
    lines.append("Parameters")
    lines.append("----------")
    for name, _ in kernel.inputs:
        lines.append(_DOC_ARGS[(kernel.space, name)])
    lines.append("")
    lines.append("Returns")
    lines.append("-------")
    lines.append("E : (L,) energies.")
    if which in ("eg", "egh"):
        lines.append(f"g : (L, {n}) gradient wrt ({var}).")
    if which == "egh":
        lines.append(f"H : (L, {n}, {n}) Hessian wrt the same variables (symmetric).")
    lines.append('"""')
    return lines


def _which_title(which: str) -> str:
    return {"e": "", "eg": " and its gradient", "egh": ", gradient and Hessian"}[which]


def _outputs(kernel: model.Kernel, which: str):
    n = kernel.n
    outs: list[tuple[str, sp.Expr]] = [("E", kernel.E)]
    if which in ("eg", "egh"):
        outs += [(f"g{i}", e) for i, e in enumerate(kernel.g)]
    zeros: list[tuple[int, int]] = []
    if which == "egh":
        for (i, j), e in sorted(kernel.H_upper.items()):
            if e == 0:
                zeros.append((i, j))
            else:
                outs.append((f"H{i}_{j}", e))
    shapes = [("E", "(L,)")]
    if which in ("eg", "egh"):
        shapes.append(("g", f"(L, {n})"))
    if which == "egh":
        shapes.append(("H", f"(L, {n}, {n})"))
    return outs, zeros, shapes


def block_source(kernel: model.Kernel, which: str) -> str:
    """Private ``_<name>_<which>(inputs..., outputs...)`` filling one block of links."""
    outs, zeros, shapes = _outputs(kernel, which)
    exprs = [e for _, e in outs]
    alldefs = _length_defs(kernel) + list(kernel.defs)
    defs, need = _needed(alldefs, exprs)
    reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("x"), order="canonical")
    results = dict(zip([name for name, _ in outs], reduced, strict=True))

    args = [name for name, _ in kernel.inputs] + [name for name, _ in shapes]
    body: list[str] = []
    for name, syms in kernel.inputs:
        if len(syms) == 1:
            continue  # per-link scalar, used as the (L,) array itself
        for i, s in enumerate(syms):
            if s in need:
                body.append(f"{s} = {name}[:, {i}]")
    for sym, val in defs:
        body.append(f"{sym} = {pyexpr(val)}")
    for sym, val in reps:
        body.append(f"{sym} = {pyexpr(val)}")
    body.append(f"E[:] = {pyexpr(results['E'])}")
    if which in ("eg", "egh"):
        for i in range(kernel.n):
            body.append(f"g[:, {i}] = {pyexpr(results[f'g{i}'])}")
    if which == "egh":
        for i, j in zeros:
            body.append(f"H[:, {i}, {j}] = 0.0")
            if i != j:
                body.append(f"H[:, {j}, {i}] = 0.0")
        for i, j in sorted(kernel.H_upper):
            if (i, j) in zeros:
                continue
            res = results[f"H{i}_{j}"]
            text = pyexpr(res)
            if i == j:
                body.append(f"H[:, {i}, {i}] = {text}")
            elif isinstance(res, sp.Symbol):
                body.append(f"H[:, {i}, {j}] = {text}")
                body.append(f"H[:, {j}, {i}] = {text}")
            else:
                body.append(f"h = {text}")
                body.append(f"H[:, {i}, {j}] = h")
                body.append(f"H[:, {j}, {i}] = h")
    lines = [f"def _{kernel.name}_{which}({', '.join(args)}):"]
    lines += ["    " + b for b in body]
    return "\n".join(lines) + "\n"


def function_source(kernel: model.Kernel, which: str) -> str:
    """Public ``<name>_<which>(...)``: allocates the outputs, runs the blocks."""
    _, _, shapes = _outputs(kernel, which)
    inputs = [name for name, _ in kernel.inputs]
    body: list[str] = []
    body += _docstring(kernel, which)
    first = kernel.inputs[0][0]
    body.append(f"{first} = np.asarray({first}, dtype=np.float64)")
    body.append(f"L = {first}.shape[0]")
    for name, syms in kernel.inputs[1:]:
        if len(syms) == 1:
            body.append(
                f"{name} = np.broadcast_to(np.asarray({name}, dtype=np.float64), (L,))"
            )
        else:
            body.append(f"{name} = np.asarray({name}, dtype=np.float64)")
    for name, shape in shapes:
        body.append(f"{name} = np.empty({shape})")
    body.append("for lo in range(0, L, CHUNK):")
    body.append("    b = slice(lo, lo + CHUNK)")
    call = ", ".join(f"{x}[b]" for x in inputs + [name for name, _ in shapes])
    body.append(f"    _{kernel.name}_{which}({call})")
    body.append("return " + ", ".join(name for name, _ in shapes))
    lines = [f"def {kernel.name}_{which}({', '.join(inputs)}):"]
    lines += ["    " + b if b else "" for b in body]
    return "\n".join(lines) + "\n"


def header(description: str) -> str:
    return (
        f"# GENERATED FILE - DO NOT EDIT BY HAND.\n"
        f"# Generated from derivations/ (equitissue link model); regenerate with:\n"
        f"#     {COMMAND}\n"
        f"# {description}\n"
        f"# ruff: noqa: E501\n"
    )


def module_source(space: str, kernels: list[model.Kernel], docstring: str) -> str:
    parts = [header(f"Vectorised {space} link kernels (energy, gradient, Hessian)."), ""]
    parts.append(f'"""{docstring}"""')
    parts.append("")
    parts.append("import numpy as np")
    parts.append("")
    names = [f"{k.name}_{w}" for k in kernels for w in ("e", "eg", "egh")]
    parts.append("__all__ = [")
    parts += [f'    "{nm}",' for nm in names]
    parts.append("]")
    parts.append("")
    parts.append("# links per block: keeps the temporaries of one block in cache")
    parts.append(f"CHUNK = {CHUNK}")
    text = "\n".join(parts) + "\n"
    for k in kernels:
        for w in ("e", "eg", "egh"):
            text += "\n\n" + function_source(k, w)
            text += "\n\n" + block_source(k, w)
    return text
