"""Policy networks for PPO.

:class:`RestingPolicy` is Stable-Baselines3's MLP actor-critic with one structural change: its
mean action is zero at the rest observation by construction. The plate at rest (zero plunge and
pitch, no motion) is an equilibrium of the open loop, so the right moment there is none; an
ordinary MLP leaves a small bias that holds the plate at a static pitch offset (the first
committed policy rested at 0.0010 rad at V = 1.95 and 0.0047 rad at V = 2.3, H = 0.5).
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy

__all__ = ["RestingPolicy"]


class RestingPolicy(ActorCriticPolicy):
    """``mean(o) = f(o) - f(0)``: the actor's output minus its output at the zero observation.

    The env's scaled observation of the plate at rest is zero (every quantity is divided by a
    scale, none is offset), so observations must not be re-centred (train without
    ``VecNormalize``'s observation normalisation). The value network is unchanged.
    """

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Distribution:
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise TypeError("RestingPolicy is for continuous (Box) actions with a Gaussian distribution")
        rest = th.zeros((1, *self.observation_space.shape), device=latent_pi.device, dtype=latent_pi.dtype)
        rest_latent = self.mlp_extractor.forward_actor(self.pi_features_extractor(rest))
        mean = self.action_net(latent_pi) - self.action_net(rest_latent)
        return self.action_dist.proba_distribution(mean, self.log_std)
