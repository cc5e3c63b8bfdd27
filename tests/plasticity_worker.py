"""Helper for tests/test_checkpoint.py: a small plasticity run that can be
killed (SIGKILL) part-way and resumed.

``python tests/plasticity_worker.py CHECKPOINT OUT`` runs :func:`run` with a
checkpoint every ``EVERY`` steps.
"""

from __future__ import annotations

import sys

import equitissue as et
from equitissue.plasticity import Plasticity, PlasticityParams, pinned_blas_threads
from equitissue.plasticity.observers import Observers

EVENTS = 400
EVERY = 20


def scene():
    """A stretched, clamped 64-particle sheet (eq fix1), built with 1 BLAS thread."""
    sheet = et.random_sheet(64, seed=4)
    with pinned_blas_threads(1):
        stretched = et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=2.0 * et.force_unit(sheet))).tissue
    return stretched, et.scenes.clamp(stretched)


def run(checkpoint=None, out=None, events: int = EVENTS):
    tissue, loads = scene()
    return Plasticity(PlasticityParams()).run(
        tissue, loads, events=events, seed=11, observe=Observers(interval=0.25),
        checkpoint=checkpoint, checkpoint_every=EVERY, checkpoint_seconds=1e9, out=out)


if __name__ == "__main__":
    run(sys.argv[1], sys.argv[2])
