"""RLlib's PPO module with ``train.py``'s resting actor: no moment at rest, by construction.

The plate at rest is an equilibrium of the open loop, so the right moment there is none; an
ordinary MLP keeps a small bias that holds the plate at a static pitch offset. As
:class:`agents.policies.RestingPolicy` does for SB3, :class:`RestingPPOTorchRLModule` takes the
actor's mean at the rest observation (``obs * rest_mask``: the operating-point channels kept, the
motion's zeroed) away from its mean at the observation; the log-std and the value function are
RLlib's own. Its exported actor is a resting :class:`agents.policy_file.MLPActor`. Importing this
module needs Ray (``pip install -e ".[distributed]"``).
"""

from __future__ import annotations

from typing import Any

import torch
from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
from ray.rllib.core.columns import Columns
from ray.rllib.core.models.base import ENCODER_OUT

__all__ = ["RestingPPOTorchRLModule", "REST_MASK"]

REST_MASK = "rest_mask"  # the model_config key: one entry per observation element, 1 on the operating point


class RestingPPOTorchRLModule(DefaultPPOTorchRLModule):
    """RLlib's default PPO module whose mean action is zero at the rest observation (module
    docstring); ``model_config["rest_mask"]`` says which observation elements keep their value
    at rest (:meth:`agents.config.TrainConfig.rest_mask`)."""

    def _resting(self, batch: dict[str, Any], output: dict[str, Any]) -> dict[str, Any]:
        """``output`` with the mean at the rest observation taken from the distribution inputs'
        mean half (a diagonal Gaussian's: the means, then the log-stds)."""
        obs = batch[Columns.OBS]
        mask = torch.as_tensor(self.model_config[REST_MASK], dtype=obs.dtype, device=obs.device)
        inputs = output[Columns.ACTION_DIST_INPUTS]
        rest = self.pi(self.encoder.actor_encoder({Columns.OBS: obs * mask})[ENCODER_OUT])
        means = inputs.shape[-1] // 2
        output[Columns.ACTION_DIST_INPUTS] = inputs - torch.cat(
            [rest[..., :means], torch.zeros_like(rest[..., means:])], -1
        )
        return output

    # the public passes RLlib calls (runners: inference and exploration; the learner: train)
    def forward_inference(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        output = super().forward_inference(batch, **kwargs)
        with torch.no_grad():
            return self._resting(batch, output)

    def forward_exploration(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        output = super().forward_exploration(batch, **kwargs)
        with torch.no_grad():
            return self._resting(batch, output)

    def forward_train(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return self._resting(batch, super().forward_train(batch, **kwargs))
