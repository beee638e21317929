"""AlphaZero-style self-play with Ranked Reward for bin packing, as an RLlib algorithm (thesis 3.1.2).

Light on import: :mod:`.config` (the ``algorithm: {name: alphazero}`` section,
registered when :mod:`rllib_ext.training` is imported) and
:mod:`.ranked_reward` need neither Ray nor torch. :func:`register` (called
lazily from ``rllib_ext.training._ensure_builders``) adds the RLlib pieces:
the ``binpack`` config builder, ``ALGORITHMS["alphazero"]`` and the
``binpack`` evaluator of ``coopmarl evaluate``.

Modules: :mod:`.network` (policy-value ResNet and its RLModule),
:mod:`.search` (PUCT tree search with network calls batched across games),
:mod:`.env_runner` (self-play EnvRunner), :mod:`.learner` (loss of thesis
eq. 3.3), :mod:`.algorithm` (AlgorithmConfig + Algorithm), :mod:`.evaluate`.
"""


def register() -> None:
    """Register the builder, the Algorithm and the evaluator (imports Ray and torch)."""
    from rllib_ext.alphazero.algorithm import register as _register

    _register()
