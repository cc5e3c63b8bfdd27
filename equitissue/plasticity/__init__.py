"""Tissue plasticity (paper section "Plasticity"): Gillespie link removal
and insertion, each event followed by re-equilibration. See
:mod:`.engine` for the model and ``docs/design.md``."""

from .engine import (
    FORCE_RULES,
    Plasticity,
    PlasticityError,
    PlasticityParams,
    PlasticRun,
    advance_rest_lengths,
    bell_force,
    insertion_candidates,
    insertion_rates,
    negative_curvature_step,
    pinned_blas_threads,
    removal_rates,
    remove_rigid_motion,
)
from .observers import EVENT_KINDS, Observers, Recorder

__all__ = [
    "EVENT_KINDS",
    "FORCE_RULES",
    "Observers",
    "PlasticRun",
    "Plasticity",
    "PlasticityError",
    "PlasticityParams",
    "Recorder",
    "advance_rest_lengths",
    "bell_force",
    "insertion_candidates",
    "insertion_rates",
    "negative_curvature_step",
    "pinned_blas_threads",
    "remove_rigid_motion",
    "removal_rates",
]
