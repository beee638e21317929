"""Emergent communication on RLlib (thesis 5): Eccles-biased REINFORCE speakers and listeners.

=================  ==========================================================
``config``         the ``algorithm`` section (``name: eccles``), pure dataclass
``biases``         positive signalling / listening, REINFORCE, entropy schedules
``modules``        speaker / listener RLModules (CNN trunk, per-partner heads)
``learner``        :class:`EcclesLearner` (TorchLearner)
``play``           vectorised play of game batches with the modules
``algorithm``      :class:`Eccles` (RLlib Algorithm; owns the carousel schedule)
``callbacks``      per-iteration accuracy and protocol metrics (``comm/...``)
``evaluation``     ``coopmarl evaluate`` for referential / carousel checkpoints
``registry``       wires all of it into the CLI registries (:func:`register`)
=================  ==========================================================

Importing this package imports neither ray nor torch.
"""
