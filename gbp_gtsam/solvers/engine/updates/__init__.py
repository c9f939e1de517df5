"""The engine's five message-update paths, one module each.

Every path computes the same thing, the outgoing factor → variable messages of the
factors that update: the Schur complement of the factor's potential plus its incoming
messages onto each slot, noise-cleaned (:mod:`~gbp_gtsam.solvers.engine.noise`),
damped, zero for a skipped factor. They differ in what they know about the potentials:

* :mod:`.generic`: any group (unary, binary, n-ary), dense ``(D, D, B)`` potentials;
  the fallback, and the reference the other paths are tested against.
* :mod:`.rank1`: a binary kind with a scalar residual, potentials stored as the
  whitened row ``v`` (``Λ = v vᵀ``): messages by Sherman–Morrison, inside the
  generic update.
* :mod:`.fused_rank1`: such a kind with a fused
  :meth:`~gbp_gtsam.factors.FactorKind.rank1_potentials`, relinearized at every
  update: relinearize, receive and send in one pass, nothing stored.
* :mod:`.support`: the fused path's kernel when the potentials touch only some
  coordinates of a slot (an inter-robot factor: positions, not velocities).
* :mod:`.pair`: a binary group whose slots share a class: both slots' messages in one
  kernel call; a linearized linear group updating as a whole (a dynamics chain)
  receives and sends in one step.

:meth:`GBPEngine.iterate <gbp_gtsam.solvers.engine.GBPEngine.iterate>` picks the path.
"""
