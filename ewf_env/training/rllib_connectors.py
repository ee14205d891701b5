"""The env runners' two connectors for the UAV-slot env (imported only with RLlib; ``rllib.py``).

RLlib's default pipelines around a runner's forward pass handle any observation space, stateful
modules and multi-agent episodes, item by item: batch the K slots' observations through a tree
per item, then after the forward pass sample the actions, unbatch every output to K items and
listify them. A slot env's observations are one (K, obs_dim) Box array and its module a
stateless MLP, so each side is one array operation here. What the runner and the learner see is
what the default pipelines give: the observations of every slot in slot order, the actions
sampled from the module's exploration (or inference) distribution with their log-probabilities,
and the module's other outputs, each as an array indexed by slot.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from ray.rllib.connectors.connector_v2 import ConnectorV2
from ray.rllib.core.columns import Columns


class SlotObservations(ConnectorV2):
    """Env to module: the K slots' last observations as one (K, obs_dim) tensor."""

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None, **kwargs) -> Any:
        obs = kwargs.get(Columns.OBS)
        if obs is None:  # after a reset the runner passes the episodes only
            obs = [episode.get_observations(-1) for episode in episodes]
        batch[Columns.OBS] = torch.from_numpy(np.stack(obs))
        return batch


class SlotActions(ConnectorV2):
    """Module to env: actions sampled as RLlib's ``GetActions`` samples them, then every output
    as a numpy array indexed by slot (the runner hands row j to slot j's episode)."""

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None, **kwargs) -> Any:
        if Columns.ACTIONS not in batch:
            dist_cls = (
                rl_module.get_exploration_action_dist_cls() if explore else rl_module.get_inference_action_dist_cls()
            )
            dist = dist_cls.from_logits(batch[Columns.ACTION_DIST_INPUTS])
            if not explore:
                dist = dist.to_deterministic()
            batch[Columns.ACTIONS] = dist.sample()
            if Columns.ACTION_LOGP not in batch:
                batch[Columns.ACTION_LOGP] = dist.logp(batch[Columns.ACTIONS])
        return {k: v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def slot_observations(env=None, spaces=None, device=None) -> SlotObservations:
    return SlotObservations()


def slot_actions(env=None, spaces=None) -> SlotActions:
    return SlotActions()
