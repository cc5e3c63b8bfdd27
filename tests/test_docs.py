"""Every public function, class and method has a numpy-style docstring."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import pydoc

import equitissue

#: Modules still to be brought under the rule (their public helpers lack sections).
PENDING: set[str] = set()
MODULES = ["equitissue"] + sorted(
    m.name for m in pkgutil.walk_packages(equitissue.__path__, "equitissue.")
    if ".kernels" not in m.name and m.name != "equitissue.__main__" and m.name not in PENDING
)


def _offenders(modules: list[str]) -> list[str]:
    """Public callables without a docstring, or with several parameters and no ``Parameters`` section."""
    out = []
    for m in modules:
        mod = importlib.import_module(m)
        names = getattr(mod, "__all__", [n for n in dir(mod) if not n.startswith("_")
                                         and getattr(getattr(mod, n), "__module__", None) == m])
        for n in names:
            obj = getattr(mod, n)
            if inspect.ismodule(obj) or not callable(obj):
                continue
            targets = [obj]
            if inspect.isclass(obj):
                targets += [f for k, f in inspect.getmembers(obj, inspect.isfunction)
                            if not k.startswith("_") and f.__qualname__.startswith(obj.__name__)]
            for t in targets:
                d = inspect.getdoc(t) or ""
                try:
                    params = [p for p in inspect.signature(t).parameters if p not in ("self", "cls")]
                except (ValueError, TypeError):
                    params = []
                issue = []
                if not d:
                    issue.append("NO DOC")
                elif params and "Parameters" not in d and len(params) > 1 and not inspect.isclass(t):
                    issue.append("no Parameters section")
                if issue:
                    out.append(f"{m} {getattr(t, '__qualname__', n)} {params[:5]} {issue}")
    return out


def test_public_api_is_documented():
    offenders = _offenders(MODULES)
    assert not offenders, "undocumented public names:\n" + "\n".join(offenders)


def test_equilibrate_docstring_sections():
    text = pydoc.render_doc(equitissue.equilibrate)
    for section in ("Parameters", "Returns", "Raises"):
        assert section in text, f"equilibrate's docstring has no {section} section"
