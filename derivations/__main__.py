"""``python -m derivations``: run the proofs, then regenerate the kernels and README."""

from __future__ import annotations

import sys
import time

from . import generate, proofs


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    t0 = time.perf_counter()
    print("derivations: running proofs")
    proofs.run_all(verbose=True)
    if "--check" in argv:
        stale = [
            rel for rel, text in generate.render().items()
            if not (generate.ROOT / rel).exists()
            or (generate.ROOT / rel).read_text(encoding="utf-8") != text
        ]
        for rel in stale:
            print(f"derivations: out of date: {rel}")
        return 1 if stale else 0
    for path in generate.write():
        print(f"derivations: wrote {path.relative_to(generate.ROOT)}")
    print(f"derivations: done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
