"""Shared pytest configuration: keep torch on one thread (the test machines are shared)."""

import torch

torch.set_num_threads(1)
