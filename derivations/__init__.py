"""Symbolic derivations of the equitissue link model and the kernel generator.

``python -m derivations`` runs the proofs (:mod:`derivations.proofs`) and regenerates
``equitissue/mechanics/kernels/`` and ``derivations/README.md`` (:mod:`derivations.generate`).
Use ``python -m derivations --check`` to run the proofs and only report stale files.
"""
