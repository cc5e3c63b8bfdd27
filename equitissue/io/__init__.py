"""Input and output: the ``.npz`` save format (:mod:`.npz`: :func:`save`,
:func:`load`), checkpoints of long runs (:mod:`.checkpoint`), ParaView
export (:mod:`.vtk`), figures (:mod:`.plot`), progress bars
(:mod:`.progress`) and the argument types of command-line options
(:mod:`.arguments`). Heavy optional dependencies (matplotlib, meshio) are
imported only when used."""

from . import arguments, checkpoint, plot, progress, vtk
from .npz import FORMAT_VERSION, load, save

__all__ = ["FORMAT_VERSION", "arguments", "checkpoint", "load", "plot", "progress", "save", "vtk"]
