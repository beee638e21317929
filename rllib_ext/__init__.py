"""Everything in coopmarl that touches Ray RLlib and Tune: env registration,
RLModules, Learners, algorithm configs, callbacks, export and the CLI.

Submodules import ray/torch lazily; importing ``rllib_ext`` itself is cheap.
"""
