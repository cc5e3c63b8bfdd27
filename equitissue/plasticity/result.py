"""The outcome of a plasticity run and the files it is saved to.

:class:`PlasticRun` holds the final equilibrium, the observer samples and
the event log (removals, eqs ``link_removal``, ``link_removal2``;
insertions, eqs ``link_insert``, ``link_insert2``; rest-length advances,
eq ``linklength``) and run statistics; :meth:`PlasticRun.save` writes them
(file formats: :mod:`equitissue.plasticity.observers`). Design notes:
``docs/design.md``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io.npz import save, write_atomic
from ..loads import Loads
from ..tissue import Tissue
from .observers import Observers
from .params import PlasticityParams

__all__ = ["PlasticRun"]


@dataclass
class PlasticRun:
    """Outcome of :meth:`Plasticity.run` (file formats: :mod:`equitissue.plasticity.observers`).

    Attributes
    ----------
    tissue : Tissue
        Final state (an equilibrium).
    loads : Loads
        The loads the run was held under.
    time : float
        Final time (s, ``1/B = 1 s``).
    n_events, n_steps : int
        Link events, and steps including capped waits and the final advance.
    reason : str
        ``"events"``, ``"until"``, ``"no_events"`` (total rate 0 and no ``until``) or
        ``"failed"`` (the ``result`` of a :class:`PlasticityError`).
    samples, events : dict of ndarray
        Observer samples and the event log.
    params : PlasticityParams
        Resolved parameters (``d0``, ``sigma`` filled in).
    observers : Observers
        What was recorded.
    seed : int
        Seed of the PCG64 generator.
    stats : dict
        Wall time, events per second, Newton iterations and factorisations
        per step, pattern rebuilds, CHOLMOD symbolic analyses.
    event_names : dict of int to str
        Name of each ``kind`` code of the event log (the built-ins
        ``link_removal`` 0, ``link_insertion`` 1, the waits 2, 3, other event
        types from 8 on: :func:`.events.event_codes`); saved in ``run.json``.
    """

    tissue: Tissue
    loads: Loads
    time: float
    n_events: int
    n_steps: int
    reason: str
    samples: dict
    events: dict
    params: PlasticityParams
    observers: Observers
    seed: int
    stats: dict = field(default_factory=dict)
    event_names: dict = field(default_factory=dict)

    def save(self, directory: str | Path) -> Path:
        """Write ``samples.npz``, ``events.npz``, ``tissue.npz`` (final state) and ``run.json``.

        ``run.json`` records the library version (``equitissue``). Every
        file is written atomically (a temporary file, then a rename).

        ``tissue.npz`` is the save format of :func:`equitissue.io.save` (the
        final tissue and the loads; :func:`equitissue.io.load` reads it).

        Parameters
        ----------
        directory : path
            Output directory (created if needed; files are overwritten).

        Returns
        -------
        pathlib.Path
            ``directory``.
        """
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        write_atomic(d / "samples.npz", lambda fh: np.savez(fh, **self.samples))
        write_atomic(d / "events.npz", lambda fh: np.savez(fh, **self.events))
        save(d / "tissue.npz", self.tissue, loads=self.loads, params=self.params.to_json(), seed=self.seed)
        from .. import __version__

        info = {"equitissue": __version__, "params": self.params.to_json(), "observers": self.observers.to_json(),
                "seed": self.seed,
                "time": self.time, "n_events": self.n_events, "n_steps": self.n_steps,
                "reason": self.reason, "stats": self.stats,
                "event_names": {str(k): v for k, v in self.event_names.items()}}
        text = json.dumps(info, indent=1, default=float).encode()
        write_atomic(d / "run.json", lambda fh: fh.write(text))
        return d
