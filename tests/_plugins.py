"""A lab's own robot as plugin source text, registered from outside ergosense by the registry
and compiled-driver tests."""

from __future__ import annotations


def skid_plugin(name: str) -> str:
    """Source of a module that registers the ``Skid`` dynamics (a single integrator whose speed
    bound is a box) under ``name``."""
    return f'''
import torch

import ergosense as es


class Skid(es.Dynamics):
    """Single integrator whose speed bound is a box (each axis at most u_max)."""

    def controls(self, v):
        return self.u_max * torch.tanh(v)

    def rollout(self, start, v, dt):
        steps = self.controls(v) * dt / 2 ** 0.5   # |step| <= u_max dt
        return torch.cat([start.unsqueeze(2), start.unsqueeze(2) + steps.cumsum(2)], dim=2)


es.register_dynamics({name!r}, Skid)
'''
