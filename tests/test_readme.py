"""Every Python snippet of the README runs, in order, in one namespace (as a reader pastes them).

The default suite runs them scaled down (fewer cells, a shorter plastic run; each substitution
must match the README text, so the README cannot drift away from what is tested); the ``slow``
marker runs them exactly as written.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"

#: (README text, smaller stand-in) for the default suite.
SMALLER = [
    ("et.random_sheet(1100, seed=0,", "et.random_sheet(150, seed=0,"),
    ("small = et.random_sheet(100, seed=1,", "small = et.random_sheet(25, seed=1,"),
    ("until=60.0", "until=2.0"),
    ("sheet = et.random_sheet(400, seed=0,", "sheet = et.random_sheet(120, seed=0,"),
    ("cell_size=10e-6)", "cell_size=10e-6, n=200)"),
]


def snippets() -> list[str]:
    """The README's ```python blocks, in order."""
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def run_all(code: list[str], where: Path, monkeypatch) -> dict:
    monkeypatch.chdir(where)
    monkeypatch.setenv("EQUITISSUE_QUIET", "1")
    namespace: dict = {"__name__": "readme"}
    for i, block in enumerate(code):
        exec(compile(block, f"README.md python block {i + 1}", "exec"), namespace)
    return namespace


def test_readme_has_the_snippets_it_documents():
    blocks = snippets()
    assert len(blocks) >= 5
    assert any("write_series" in b and "frames = " in b for b in blocks)


def test_readme_snippets_run_scaled_down(tmp_path, monkeypatch):
    code = "\n\x00".join(snippets())
    for text, smaller in SMALLER:
        assert text in code, f"README no longer contains {text!r}: update SMALLER"
        code = code.replace(text, smaller)
    ns = run_all(code.split("\n\x00"), tmp_path, monkeypatch)
    assert ns["result"].converged and ns["run"].n_events > 0
    assert (tmp_path / "run.pvd").exists() and (tmp_path / "small.vtu").exists()
    assert ns["saved"]["tissue"].n_particles == ns["result"].tissue.n_particles


@pytest.mark.slow
def test_readme_snippets_run_as_written(tmp_path, monkeypatch):
    ns = run_all(snippets(), tmp_path, monkeypatch)
    assert ns["result"].converged and (tmp_path / "run.pvd").exists()
