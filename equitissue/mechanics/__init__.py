"""The model's mechanics (paper section "Mechanics"): link geometry, the
hand-written paper-form forces and energy, the generated kernels of the
link energy (:mod:`.kernels`, never edited by hand) and their composition
per link (:mod:`.terms`); the cells' virial stress (:mod:`.stress`). See ``docs/design.md`` section 1."""

from .paper_form import energy, forces, link_energies, link_forces
from .stress import cell_normals, cell_stress, cell_tension

__all__ = ["cell_normals", "cell_stress", "cell_tension", "energy", "forces", "link_energies", "link_forces"]
