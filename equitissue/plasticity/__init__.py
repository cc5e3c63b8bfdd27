"""Tissue plasticity: Gillespie link removal and insertion, each event
followed by Newton re-equilibration (paper, section "Plasticity").

Modules, one job each (design notes: ``docs/design.md``):

* :mod:`.params`: :class:`PlasticityParams` (the rules' constants),
  :data:`FORCE_RULES`, :class:`PlasticityError`;
* :mod:`.rates`: the rates of removal (eqs ``link_removal``,
  ``link_removal2``) and insertion (eqs ``link_insert``, ``link_insert2``,
  with the segment-crossing test) and the rest-length process (eq
  ``linklength``), pure functions;
* :mod:`.protocol`: the event protocol (:class:`EventType`, :class:`Context`,
  :class:`Change`, :func:`register_event`, the link rule of new links);
* :mod:`.link_events`: the built-in event types :class:`LinkRemoval` and
  :class:`LinkInsertion` (:func:`builtin_events`);
* :mod:`.events`: the Gillespie draw of a step, :class:`EventKind` and the
  log codes of event types;
* :mod:`.schedule`: loads that change during a run (a list of ``(time,
  Loads)`` or a function of time);
* :mod:`.reequilibrate`: equilibrium after a step (Newton, negative
  curvature escapes, continuation) on one Workspace;
* :mod:`.neighbours`: the Delaunay triangulation of the insertion
  candidates, kept and repaired from step to step (the same edges as Qhull);
* :mod:`.regauge`: the kept factorisation on free sheets, across a change of
  the zero-mode pins;
* :mod:`.cells`: the :class:`Division` and :class:`Extrusion` event types
  (cells that divide and leave);
* :mod:`.engine`: the event loop;
* :mod:`.leap`: leap mode's window bounds (``Plasticity.run(..., leap=eps)``:
  several link events per re-equilibration);
* :mod:`.state`: the run's state and its checkpoint format;
* :mod:`.run`: :class:`Plasticity` (run, resume); :mod:`.result`:
  :class:`PlasticRun`; :mod:`.observers`: samples, event log and files.

The saddle escape and the rigid-body gauge are solver tools:
:func:`equitissue.solvers.stability.negative_curvature_step`,
:func:`equitissue.solvers.gauge.remove_rigid_motion` (re-exported here).

Usage::

    import equitissue as et
    from equitissue.plasticity import Observers, Plasticity, PlasticityParams

    run = Plasticity(PlasticityParams()).run(tissue, loads, until=100.0, seed=1,
                                             observe=Observers(interval=1.0),
                                             checkpoint="out/ckpt.npz", out="out")
    run.samples["group_force"]            # reactions on the clamps (Fig. 5)
    Plasticity.resume("out/ckpt.npz")     # after a crash: continues bit for bit

The model
---------
* Removal of link ``l`` at rate ``A exp(F_l / F*_l) (1 - alpha (u_l.p)^2)``
  (eqs ``link_removal``, ``link_removal2``), ``F*_l`` per link.
* Insertion between every unlinked pair of Delaunay (Voronoi) neighbours
  closer than ``d_max`` at rate ``B (1 - d/d_max) (1 - alpha + alpha (u.p)^2)``
  (eqs ``link_insert``, ``link_insert2``). New links are stress free
  (:meth:`Tissue.add_links`). Neighbours are the Delaunay edges of
  :func:`equitissue.build.delaunay_links`; in the plane the triangulation is
  kept from step to step and repaired by edge flips
  (:class:`.neighbours.PlanarDelaunay`, Qhull again whenever a test is too
  close to call), which gives the same edges as triangulating afresh.
* Gillespie: the waiting time is exponential with the total rate ``R``,
  ``P(tau) = R exp(-R tau)`` (the paper's formula is misprinted), the event
  is drawn with probability proportional to its rate. When ``R = 0`` and the
  run has no ``until``, no event can happen and the run ends
  (``reason = "no_events"``) rather than capping waits for ever.
* Rest lengths follow eq ``linklength``, ``d ell/dt = C (d0 - ell) + xi``, an
  Ornstein-Uhlenbeck process, advanced exactly over each waiting time tau:
  ``ell <- d0 + (ell - d0) e^{-C tau} + sqrt(sigma/(2C) (1 - e^{-2C tau})) N(0,1)``
  (clipped at 0). Noise convention: ``<xi(t) xi(t')> = sigma delta(t - t')``,
  i.e. ``sigma`` is the paper's "variance" read as the noise intensity; the
  stationary spread of ``ell`` is ``sqrt(sigma / (2C))``.
* After every event (and every capped wait), mechanical equilibrium is
  found by Newton (:func:`equitissue.equilibrate`) warm started from the
  previous one, with a :class:`~equitissue.Workspace` whose sparsity
  pattern holds the links and all Delaunay pairs closer than
  ``d_max (1 + pattern_margin)``; it is rebuilt only when an inserted pair is
  not in it. The workspace also keeps the last CHOLMOD factorisation
  (``reuse_factor``): Newton's first steps after an event are chord steps
  with it, corrected exactly for the changed link by the Woodbury identity
  (:mod:`equitissue.solvers.chord`), and it refactorises only when a step fails to
  cut the residual tenfold (about one event in six at N = 1100). On a free
  sheet (no loads at all) the zero-mode pins Newton chooses move from event to
  event; the kept factor then serves across the change of pins
  (:class:`.regauge.FreeSheetMemory`: solved in its own pins, moved along the
  rigid modes onto the new ones). The
  convergence test (``tol``, checked again with the paper-form forces) is
  the same either way. When Newton stalls, up to six steps along a negative
  curvature direction are tried, then continuation (:mod:`.reequilibrate`).
  A step whose re-equilibration fails stops the run with
  :class:`PlasticityError` after writing a checkpoint of the last good state.

Defaults (:class:`PlasticityParams`; time unit ``1/B = 1 s``)
----------------------------------------------------------------
From the paper: ``B = 1``, ``A = B/60`` (``B/A = 60 s``), ``C = B/60``
(``B/C = 60 s``), ``d_max = 2``, ``F* = F0/3`` (the tissue's default
``f_star``), ``d0`` = mean rest length at the start of the run. Not fixed by
the paper, chosen here:

* ``k1``, ``k2``, ``k3`` of new links: the tissue's ``link_defaults``, i.e.
  those it was built with (``random_sheet``: ``k1 = k2 = 0.01 k3``, the
  paper's example of a columnar epithelium, aspect ratio 1:3; the paper
  does not state them for its plasticity runs; ``k3 = 1``).

* ``sigma = 2 C (0.05 d0)^2``: stationary rest-length spread 5% of ``d0``
  (the reference code's noise gives 4.6%).
* ``alpha = 0`` (isotropic), ``p = e_x``.
* ``force_rule = "axial"``: ``F_l = k3 (d - ell)``, signed, so compressed
  links live longer than unloaded ones, smoothly. Options: ``"magnitude"``
  (``|F_A|``, the link's whole force incl. the shear from bending) and
  ``"reference"`` (the authors' code: ``|F_A|``, compressed links, ``d <
  ell``, never removed).
* ``max_wait = 1.0``: the reference code's cap; a drawn wait longer than it
  is cut, no event happens, the rest lengths advance by ``max_wait`` and the
  rates are recomputed (exact, by memorylessness, for fixed rates; it tracks
  rates that drift between events). ``None`` disables it.
* ``reject_crossing = True``: in 2D a candidate that would cross an existing
  link is not a candidate (reference code). Crossing links that arise by
  deformation are not removed (the reference code removes them).
* ``hardening = 10``: ``F*`` multiplier of links touching ``hardened``
  particles (creep study: "more stable links").
* ``tol = 1e-9`` (force units) and ``max_iter = 50`` for Newton.
* ``remove_rigid_motion = True``: the equilibrium of a part free to move is
  defined only up to a rigid motion (Newton pins its zero modes somewhere),
  so each step's rigid translation of every connected component without
  anchors or fixed translations is removed, and also its rigid rotation if
  it carries no external force or torque: the gauge of the paper's
  overdamped relaxation, under which internal forces move neither the
  centroid nor, to first order, the orientation (``sum dr = 0``,
  ``sum (r - rbar) x dr + sum dtheta = 0``). Without it a free sheet drifts
  by a random walk that dominates sampled velocities (Fig. 8).

Reproducibility
---------------
One ``numpy.random.Generator`` (PCG64, ``seed``) drives everything, in a fixed
order per step: wait, event choice, rest-length noise, then whatever the chosen
event type's ``apply`` draws. Same seed, same
trajectory bit for bit. A checkpoint holds the whole state (tissue, loads,
generator state, time, counters, recorded samples and events, and the
Workspace's ``pattern_links`` and its kept factorisation's matrix and link
set (:meth:`FactorMemory.state <equitissue.solvers.chord.FactorMemory.state>`), so a
resumed run builds the same sparsity pattern, the same CHOLMOD ordering, the
same factor and so the same rounding; layout: :mod:`.state`). Dense BLAS
inside CHOLMOD (and numpy) is threaded, and OpenBLAS with 2 threads gives
different bits than with 1 (measured: studies/RESULTS.md, "Plasticity"), so
a run limits every BLAS and OpenMP pool of the process to ``blas_threads``
threads (default 1, stored in the checkpoint and used again on resume)
through threadpoolctl (:func:`equitissue.solvers.threads.limited`, which
knows OpenBLAS, MKL, BLIS and the OpenMP runtimes) and restores the previous
counts afterwards. ``pinned_blas_threads`` is the same context manager
under its older name.
"""

from ..solvers.gauge import remove_rigid_motion
from ..solvers.stability import negative_curvature_step
from ..solvers.threads import limited as pinned_blas_threads
from .cells import Division, Extrusion
from .events import EVENT_KINDS, FIRST_USER_CODE, EventKind
from .link_events import LinkInsertion, LinkRemoval, builtin_events
from .observers import Observers, Recorder
from .params import FORCE_RULES, PlasticityError, PlasticityParams
from .protocol import Change, Context, EventType, default_link_rule, event_type, register_event
from .rates import advance_rest_lengths, bell_force, insertion_candidates, insertion_rates, removal_rates
from .result import PlasticRun
from .run import Plasticity

__all__ = [
    "EVENT_KINDS",
    "FIRST_USER_CODE",
    "FORCE_RULES",
    "Change",
    "Context",
    "Division",
    "EventKind",
    "EventType",
    "Extrusion",
    "LinkInsertion",
    "LinkRemoval",
    "Observers",
    "PlasticRun",
    "Plasticity",
    "PlasticityError",
    "PlasticityParams",
    "Recorder",
    "advance_rest_lengths",
    "bell_force",
    "builtin_events",
    "default_link_rule",
    "event_type",
    "insertion_candidates",
    "insertion_rates",
    "negative_curvature_step",
    "pinned_blas_threads",
    "register_event",
    "remove_rigid_motion",
    "removal_rates",
]
