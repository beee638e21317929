"""Pure simulators for coopmarl: numpy cores, PettingZoo/gymnasium APIs, heuristics.

Nothing under ``envs`` imports ray or torch. Each simulator package
``envs.<name>`` exposes ``parallel_env(**config)`` (PettingZoo) and the
baseline protocol described in :mod:`envs.registry`.
"""
