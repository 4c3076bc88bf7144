"""Policy networks for PPO.

:class:`RestingPolicy` is Stable-Baselines3's MLP actor-critic with one structural change: its
mean action is zero at the rest observation by construction. The plate at rest (zero plunge and
pitch, no motion) is an equilibrium of the open loop, so the right moment there is none; an
ordinary MLP leaves a small bias that holds the plate at a static pitch offset (the first
committed policy rested at 0.0010 rad at V = 1.95 and 0.0047 rad at V = 2.3, H = 0.5).
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor

__all__ = ["RestingPolicy", "RestingExtractor"]


class RestingExtractor(MlpExtractor):
    """SB3's MLP extractor whose actor latent is ``g(o) - g(o * rest_mask)``: zero at rest."""

    def __init__(self, *args, rest_mask: th.Tensor, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.register_buffer("rest_mask", rest_mask, persistent=False)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features) - self.policy_net(features * self.rest_mask.to(features.dtype))


class RestingPolicy(ActorCriticPolicy):
    """``mean(o) = A (g(o) - g(rest(o)))``: the actor's latent minus its latent at the observation
    of the plate at rest, ``rest(o) = o * rest_mask``, through an action layer without bias
    (the bias cancels in ``f(o) - f(rest(o))`` anyway: the same family as subtracting the whole
    output at rest).

    The env's scaled observation of the plate at rest is zero in every channel of the plate's
    motion (each quantity is divided by a scale, none is offset); the operating-point channels
    (measured airspeed and height) keep their values at rest, and ``rest_mask`` (one entry per
    observation element: 1 on those channels, 0 elsewhere; default all 0) says which they are.
    Observations must not be re-centred (train without ``VecNormalize``'s observation
    normalisation), and the features must be the flattened observation (SB3's default for a Box).
    The value network is unchanged.
    """

    def __init__(self, *args, rest_mask: list[float] | None = None, **kwargs) -> None:
        self._rest_mask = rest_mask
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise TypeError("RestingPolicy is for continuous (Box) actions with a Gaussian distribution")
        with th.no_grad():  # initialised to 0 already (orthogonal init); frozen, for it cancels at rest
            self.action_net.bias.zero_()
        self.action_net.bias.requires_grad_(False)

    def _build_mlp_extractor(self) -> None:
        size = int(self.features_dim)
        mask = th.zeros(size) if self._rest_mask is None else th.as_tensor(self._rest_mask, dtype=th.float32)
        if mask.shape != (size,):
            raise ValueError(f"RestingPolicy: rest_mask has {mask.numel()} entries for {size} features")
        self.mlp_extractor = RestingExtractor(
            self.features_dim, net_arch=self.net_arch, activation_fn=self.activation_fn, device=self.device,
            rest_mask=mask,
        )  # fmt: skip
