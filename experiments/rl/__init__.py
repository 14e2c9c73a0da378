"""Reinforcement learning in the SwarmControl env: SB3 training with shared parameters, behaviour
cloning from SwarmControl, evaluation against the controllers, RLlib, and a learner benchmark.

Needs the ``rl`` extra (torch, stable-baselines3, supersuit); RLlib needs the ``ray`` extra. See docs/rl.md.
"""
