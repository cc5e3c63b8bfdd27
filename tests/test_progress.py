"""Progress bars: shown on a terminal, silent with --quiet, off a terminal, or EQUITISSUE_QUIET."""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import sys
import termios

import pytest

from equitissue.io.progress import progress, silenced

pytest.importorskip("tqdm")

_RUN = [sys.executable, "-m", "equitissue", "run", "intercalation", "--n", "49", "--events", "40"]


def _on_terminal(args: list[str], tmp_path, env: dict | None = None) -> tuple[int, str]:
    """Run ``args`` with stderr on a pseudo-terminal; return (exit code, what the terminal saw)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # a 120-column terminal
    proc = subprocess.Popen(args + ["--out", str(tmp_path)], stdout=subprocess.DEVNULL, stderr=slave,
                            env={**os.environ, **(env or {})})
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    return proc.wait(timeout=300), seen.decode(errors="replace")


def test_a_gillespie_run_shows_a_bar_on_a_terminal(tmp_path):
    code, seen = _on_terminal(_RUN, tmp_path)
    assert code == 0
    assert "plasticity" in seen and "events" in seen and "steps/s" in seen


@pytest.mark.parametrize("how", ["flag", "environment"])
def test_quiet_silences_the_bar(tmp_path, how):
    args = [*_RUN[:3], "--quiet", *_RUN[3:]] if how == "flag" else _RUN
    code, seen = _on_terminal(args, tmp_path, env={"EQUITISSUE_QUIET": "1"} if how == "environment" else None)
    assert code == 0
    assert "plasticity" not in seen and "steps/s" not in seen


def test_no_bar_off_a_terminal(capfd, monkeypatch):
    monkeypatch.delenv("EQUITISSUE_QUIET", raising=False)
    assert silenced()  # pytest captures stderr: not a terminal
    with progress(10, "anything") as bar:
        bar.update(3)
        bar.set_postfix_str("x")
    assert "anything" not in capfd.readouterr().err
