"""What the zoo subprocess tests share (not a test module): the child environment and a tiny PFPN SAC entry."""

from __future__ import annotations

import os

#: One thread, no GPU, no warnings: the environment of every zoo subprocess in the tests.
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": "", "PYTHONWARNINGS": "ignore"}
#: A PFPN SAC entry that trains for a few updates (the -optimize tests' trials).
TINY_SAC_YAML = """
Pendulum-v1:
  n_timesteps: 300
  policy: 'PFPNMlpPolicy'
  learning_starts: 260
  buffer_size: 1000
  policy_kwargs: "dict(n_particles=5)"
"""
