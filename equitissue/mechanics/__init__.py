"""The model's mechanics (paper section "Mechanics"): link geometry, the
hand-written paper-form forces and energy, the generated kernels of the
link energy (:mod:`.kernels`, never edited by hand) and their composition
per link (:mod:`.terms`). See ``docs/design.md`` section 1."""

from .paper_form import energy, forces, link_energies, link_forces

__all__ = ["energy", "forces", "link_energies", "link_forces"]
