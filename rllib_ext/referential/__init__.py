"""The referential wing (thesis 5): Eccles-biased REINFORCE speakers and listeners, the Communication Carousel.

=================  ==========================================================
``config``         the ``algorithm`` section (``name: eccles``) and the ``model`` section
``biases``         positive signalling / listening, REINFORCE, entropy schedules
``modules``        speaker / listener RLModules (CNN trunk, per-partner heads)
``learner``        :class:`EcclesLearner` (TorchLearner)
``games``          one round of games, numpy only (observation layout, metrics per batch)
``play``           vectorised play of game batches with the modules
``env``            RLlib env registration of both games
``algorithm``      :class:`Eccles` (RLlib Algorithm; owns the carousel schedule)
``builder``        the AlgorithmConfig (the wing's ``build`` hook)
``callbacks``      per-iteration accuracy and protocol metrics (``comm/...``)
``evaluation``     ``coopmarl evaluate`` for referential / carousel checkpoints (``--plot``: the protocol figure)
``export``         every speaker and listener as TorchScript (+ ONNX) and plain tensors
``weights``        the speakers and listeners rebuilt from plain tensors (``coopmarl infer --weights-only``)
``deploy``         the Ray-free ``coopmarl infer`` of that artefact
``plots``          pairwise reward heatmaps, the protocol figure, ``coopmarl plot``'s heuristics
=================  ==========================================================

Importing this package imports neither ray nor torch.
"""

from rllib_ext.domains import Capabilities, Domain
from rllib_ext.referential.config import ALGORITHM_NAME, CommModelSection, EcclesSection

DOMAIN = Domain(
    name="referential",
    envs=("referential", "carousel"),
    algorithms={ALGORITHM_NAME: EcclesSection},
    algorithm_classes={ALGORITHM_NAME: "rllib_ext.referential.algorithm:Eccles"},
    model_section=CommModelSection,
    build="rllib_ext.referential.builder:build_comm_config",
    evaluate="rllib_ext.referential.evaluation:evaluate_comm",
    export="rllib_ext.referential.export:export",
    infer="rllib_ext.referential.deploy:infer",
    plot_heuristics="rllib_ext.referential.plots:plot_heuristics",
    # result keys: the ``comm`` dict of every result.json row (rllib_ext.referential.callbacks);
    # the third name is the heuristics' metric drawn beside it (on the validation split)
    plot_panels=(
        ("comm/train_reward", "training reward (sampled games)", "mean_reward"),
        ("comm/validation_accuracy", "validation accuracy (greedy)", "accuracy"),
        ("comm/effective_cardinality", "effective cardinality c(B) (validation)", "effective_cardinality"),
    ),
    summary_metrics=("comm/*",),
    # no EnvRunner metrics: the learner plays its own games (rllib_ext.referential.callbacks)
    metric_keys=tuple(
        f"comm/{k}"
        for k in (
            "train_reward",
            "train_accuracy",
            "validation_accuracy",
            "test_accuracy",
            "effective_cardinality",
            "message_entropy",
            "conditional_message_entropy",
            "conditional_label_entropy",
            "mutual_information",
            "entropy_weight",
            "episodes",
            "epoch",
            "updates",
            "phase",
            "pairwise_episode",
        )
    ),
    # the learner plays its own batches of games in the trial's process
    capabilities=Capabilities(remote_env_runners=False, vector_envs=False, exportable=True),
)
