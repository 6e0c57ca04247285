"""A policy whose every action entry is a histogram over bins, not a Gaussian.

``algo.action_bins=K`` gives each of the action's entries K logits over K bins of equal
width, centred on K evenly spaced values from -1 to 1 (so that the full commands are
reachable): a piecewise-uniform density. Where the labels of one observation split two
ways (round a column left or right), a Gaussian's mean regressed onto them lies between
the two, and may fly into what both avoid; a histogram holds both, and its mode takes
one (Shafiullah et al. 2022 and Brohan et al. 2023 discretize actions for this reason).

The deterministic action (``predict(deterministic=True)``, evaluation, the ONNX export)
is the mode refined within its bin: the probability-weighted mean of the centres of the
most likely bin and its two neighbours. Imitation fits the logits by cross-entropy onto
two-hot labels (a label between two centres splits its mass between them in proportion
to nearness), so that refined mode reproduces a label that lies between centres. PPO's
sample, log-probability and entropy are the histogram's own.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn


def bin_centres(bins: int) -> torch.Tensor:
    """The centres of the ``bins`` bins: evenly spaced from -1 to 1, 2 / (bins - 1) apart."""
    return torch.linspace(-1.0, 1.0, bins, dtype=torch.float32)


def refined_mode(logits: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """(..., K) logits -> (...) the most likely bin's neighbourhood mean: the centres of
    it and its two neighbours (one at either end) weighted by their probabilities."""
    bins = logits.shape[-1]
    best = logits.argmax(dim=-1, keepdim=True)
    index = best + torch.tensor([-1, 0, 1], device=logits.device)
    inside = (index >= 0) & (index < bins)
    index = index.clamp(0, bins - 1)
    near = logits.gather(-1, index)
    weight = torch.exp(near - logits.gather(-1, best)) * inside
    return (weight * centres[index]).sum(dim=-1) / weight.sum(dim=-1)


def two_hot(target: torch.Tensor, bins: int) -> torch.Tensor:
    """(...) values in [-1, 1] -> (..., K) distributions over the bins: each value's mass
    split between the two centres around it, in proportion to nearness."""
    position = (target.clamp(-1.0, 1.0) + 1.0) * (bins - 1) / 2.0
    low = position.floor().long().clamp(max=bins - 2)
    upper = position - low
    out = torch.zeros(*target.shape, bins, device=target.device)
    out.scatter_(-1, low.unsqueeze(-1), (1.0 - upper).unsqueeze(-1))
    return out.scatter_add_(-1, (low + 1).unsqueeze(-1), upper.unsqueeze(-1))


class BinnedDistribution(Distribution):
    """Independent histograms over ``bins`` bins centred from -1 to 1, one per action entry."""

    def __init__(self, action_dim: int, bins: int) -> None:
        super().__init__()
        self.action_dim, self.bins = int(action_dim), int(bins)
        self.width = 2.0 / (self.bins - 1)
        self.centres = bin_centres(self.bins)
        self.logits: torch.Tensor | None = None

    def proba_distribution_net(self, latent_dim: int) -> nn.Module:
        return nn.Linear(latent_dim, self.action_dim * self.bins)

    def proba_distribution(self, action_logits: torch.Tensor) -> BinnedDistribution:
        # The logits alone: the deterministic action needs no normalization, and the
        # log-probabilities are taken when PPO or the fit asks for them.
        self.logits = action_logits.view(-1, self.action_dim, self.bins)
        self.centres = self.centres.to(action_logits.device)
        return self

    def log_probs(self) -> torch.Tensor:
        """(batch, action_dim, bins) log-probabilities of the bins."""
        return torch.log_softmax(self.logits, dim=-1)

    def bin_of(self, actions: torch.Tensor) -> torch.Tensor:
        return torch.round((actions + 1.0) / self.width).long().clamp(0, self.bins - 1)

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        # The density of a piecewise-uniform histogram: the bin's probability over its width.
        chosen = self.log_probs().gather(-1, self.bin_of(actions).unsqueeze(-1)).squeeze(-1)
        return (chosen - math.log(self.width)).sum(dim=1)

    def entropy(self) -> torch.Tensor:
        log_p = self.log_probs()
        per_entry = -(log_p.exp() * log_p).sum(dim=-1) + math.log(self.width)
        return per_entry.sum(dim=1)

    def sample(self) -> torch.Tensor:
        chosen = torch.distributions.Categorical(logits=self.logits, validate_args=False).sample()
        centre = self.centres[chosen]
        return centre + (torch.rand_like(centre) - 0.5) * self.width

    def mode(self) -> torch.Tensor:
        return refined_mode(self.logits, self.centres)

    def cross_entropy(self, labels: torch.Tensor) -> torch.Tensor:
        """Per sample, the mean over the action's entries of the cross-entropy of the
        histograms against the two-hot ``labels``."""
        return -(two_hot(labels, self.bins) * self.log_probs()).sum(dim=-1).mean(dim=1)

    def actions_from_params(self, action_logits: torch.Tensor, deterministic: bool = False):
        self.proba_distribution(action_logits)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, action_logits: torch.Tensor):
        actions = self.actions_from_params(action_logits)
        return actions, self.log_prob(actions)


class BinnedPolicy(ActorCriticPolicy):
    """SB3's MLP actor-critic with :class:`BinnedDistribution` for its actions."""

    def __init__(self, *args: Any, bins: int = 51, **kwargs: Any) -> None:
        self.bins = int(bins)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Any) -> None:
        # SB3 builds the Gaussian head (its mean layer and log std); the histogram's
        # logits layer replaces it, initialized as SB3 initializes an action layer.
        super()._build(lr_schedule)
        self.action_dist = BinnedDistribution(self.action_space.shape[0], self.bins)
        self.action_net = self.action_dist.proba_distribution_net(
            self.mlp_extractor.latent_dim_pi
        )
        del self.log_std
        if self.ortho_init:
            self.action_net.apply(lambda m: self.init_weights(m, gain=0.01))
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> BinnedDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "bins": self.bins}
