"""Policy networks for PPO and SAC.

:class:`RestingPolicy` is Stable-Baselines3's MLP actor-critic with one structural change: its
mean action is zero at the rest observation by construction; :class:`RestingSACPolicy` is SAC's
policy with the same change to its actor. The plate at rest (zero plunge and
pitch, no motion) is an equilibrium of the open loop, so the right moment there is none; an
ordinary MLP leaves a small bias that holds the plate at a static pitch offset (the first
committed policy rested at 0.0010 rad at V = 1.95 and 0.0047 rad at V = 2.3, H = 0.5).
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy

__all__ = ["RestingPolicy", "RestingExtractor", "RestingSACPolicy", "RestingActor"]


def _rest_mask(rest_mask: list[float] | None, size: int, owner: str) -> th.Tensor:
    """``(size,)`` float32: 1 on the features kept at rest (the operating point), 0 elsewhere."""
    mask = th.zeros(size) if rest_mask is None else th.as_tensor(rest_mask, dtype=th.float32)
    if mask.shape != (size,):
        raise ValueError(f"{owner}: rest_mask has {mask.numel()} entries for {size} features")
    return mask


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
        mask = _rest_mask(self._rest_mask, int(self.features_dim), "RestingPolicy")
        self.mlp_extractor = RestingExtractor(
            self.features_dim, net_arch=self.net_arch, activation_fn=self.activation_fn, device=self.device,
            rest_mask=mask,
        )  # fmt: skip


class RestingActor(Actor):
    """SAC's squashed-Gaussian actor with the mean ``A (g(o) - g(rest(o)))`` of
    :class:`RestingPolicy`: its deterministic action ``tanh(mean)`` is zero at rest. The log
    standard deviation is SAC's own (a layer on ``g(o)``); its bias starts at ``log_std_init``,
    the exploration the PPO policies start with (SAC's layer would start near 0: a standard
    deviation of full command before the squash, which strikes the ground in the first steps)."""

    def __init__(self, *args, rest_mask: th.Tensor, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("RestingActor: state-dependent exploration (use_sde) is not supported")
        self.register_buffer("rest_mask", rest_mask, persistent=False)
        with th.no_grad():  # the bias cancels in f(o) - f(rest(o)): frozen at 0
            self.mu.bias.zero_()
            self.log_std.bias.fill_(self.log_std_init)
        self.mu.bias.requires_grad_(False)

    def get_action_dist_params(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        features = self.extract_features(obs, self.features_extractor)
        latent = self.latent_pi(features)
        mean = self.mu(latent) - self.mu(self.latent_pi(features * self.rest_mask.to(features.dtype)))
        return mean, th.clamp(self.log_std(latent), LOG_STD_MIN, LOG_STD_MAX), {}


class RestingSACPolicy(SACPolicy):
    """SAC's policy (actor and twin critics) whose actor is a :class:`RestingActor`; ``rest_mask``
    as for :class:`RestingPolicy`. The critics are SAC's own."""

    def __init__(self, *args, rest_mask: list[float] | None = None, **kwargs) -> None:
        self._rest_mask = rest_mask
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> RestingActor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        mask = _rest_mask(self._rest_mask, int(kwargs["features_dim"]), "RestingSACPolicy")
        return RestingActor(**kwargs, rest_mask=mask).to(self.device)
