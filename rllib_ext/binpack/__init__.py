"""The bin-packing wing (thesis 3.1): AlphaZero-style self-play with Ranked Reward, as an RLlib algorithm.

=================  ==========================================================
``config``         the ``algorithm: {name: alphazero}`` section (pure dataclass)
``ranked_reward``  the Ranked-Reward buffer (thesis 3.1.2; numpy)
``network``        policy-value ResNet and its RLModule
``search``         PUCT tree search with network calls batched across games
``policy``         acting with a policy-value network: the evaluation search or the network alone (Ray-free)
``env_runner``     the self-play EnvRunner
``learner``        the loss of thesis eq. 3.3
``algorithm``      AlgorithmConfig + Algorithm (the wing's ``build`` hook)
``evaluation``     ``coopmarl evaluate`` beside HVRAA, Lego and plain MCTS
``export``         the policy-value network as TorchScript (+ ONNX) with the evaluation search settings
``deploy``         the Ray-free ``coopmarl infer`` of that artefact (search or network mode)
``weights``        the network rebuilt from plain tensors + JSON architecture (``infer --weights-only``)
``plots``          packings beside HVRAA and the optimum; the heuristics drawn by ``coopmarl plot``
=================  ==========================================================

Importing this package imports neither ray nor torch.
"""

from rllib_ext.binpack.config import AlphaZeroSection
from rllib_ext.domains import Capabilities, Domain

DOMAIN = Domain(
    name="binpack",
    envs=("binpack",),
    algorithms={"alphazero": AlphaZeroSection},
    algorithm_classes={"alphazero": "rllib_ext.binpack.algorithm:AlphaZero"},
    model_section=None,
    model_section_hint="the network is set with algorithm.channels, algorithm.blocks_per_stage and algorithm.hidden",
    build="rllib_ext.binpack.algorithm:build_binpack_config",
    evaluate="rllib_ext.binpack.evaluation:evaluate_binpack",
    export="rllib_ext.binpack.export:export",
    infer="rllib_ext.binpack.deploy:infer",
    plot_heuristics="rllib_ext.binpack.plots:plot_heuristics",
    plot_panels=(
        ("env_runners/mean_reward", "self-play reward r = H*/H", "mean_reward"),
        ("env_runners/optimality_ratio", "optimality ratio P(H = C*)", "optimality_ratio"),
        ("env_runners/utilisation", "utilisation", "utilisation"),
    ),
    summary_metrics=(
        "env_runners/episode_return_mean",
        "env_runners/num_env_steps_sampled_lifetime",
        "env_runners/mean_reward",
        "env_runners/optimality_ratio",
        "env_runners/utilisation",
    ),
    # the self-play runner's episode metrics (the builder checks env_runners/ names the same way)
    metric_keys=(
        "env_runners/episode_return_mean",
        "env_runners/mean_reward",
        "env_runners/optimality_ratio",
        "env_runners/utilisation",
        "alphazero/*",
    ),
    capabilities=Capabilities(vector_envs=False, exportable=True),
)
