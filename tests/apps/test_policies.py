"""``algo.action_bins``: every action entry a histogram over bins centred from -1 to 1."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swarmkit.apps.policies import BinnedDistribution, bin_centres, refined_mode, two_hot


def test_two_hot_labels_split_between_the_two_nearest_centres_and_the_mode_undoes_them():
    centres = bin_centres(5)
    assert centres.tolist() == [-1.0, -0.5, 0.0, 0.5, 1.0]
    labels = torch.tensor([0.1, -1.0, 1.0, 0.55, 1.7])
    # 0.1 lies a fifth of the way from 0 to 0.5: 0.8 and 0.2; 0.55 a tenth of the way
    # from 0.5 to 1: 0.9 and 0.1; the bounds on their centres; 1.7 clamped to 1.
    want = [
        [0, 0, 0.8, 0.2, 0],
        [1, 0, 0, 0, 0],
        [0, 0, 0, 0, 1],
        [0, 0, 0, 0.9, 0.1],
        [0, 0, 0, 0, 1],
    ]
    hot = two_hot(labels, 5)
    np.testing.assert_allclose(hot.numpy(), np.array(want), atol=1e-6)
    # As probabilities, their refined mode is the label (clamped to [-1, 1]).
    mode = refined_mode(torch.log(hot + 1e-12), centres)
    assert mode.tolist() == pytest.approx([0.1, -1.0, 1.0, 0.55, 1.0], abs=1e-6)


def test_the_refined_mode_keeps_the_likeliest_bin_and_its_neighbours_only():
    centres = bin_centres(5)
    # Probabilities 0.3 at -1 and 0.4 at 0.5 with 0.2 at 0 and 0.1 at 1: the mode's
    # neighbourhood is 0, 0.5 and 1, whose mean by weight is (0 + 0.2 + 0.1) / 0.7.
    p = torch.tensor([0.3, 0.0, 0.2, 0.4, 0.1])
    assert refined_mode(torch.log(p + 1e-30), centres).item() == pytest.approx(0.3 / 0.7)
    # The histogram's mean would be -0.3 + 0.2 + 0.1 = 0.0.
    assert (p * centres).sum().item() == pytest.approx(0.0, abs=1e-7)


def test_the_histogram_is_a_density_with_samples_in_their_bins():
    d = BinnedDistribution(action_dim=2, bins=5)
    # Entry 0 uniform; entry 1 all on its third bin (centre 0).
    logits = torch.tensor([[0.0] * 5 + [-50.0, -50.0, 0.0, -50.0, -50.0]])
    d.proba_distribution(logits.repeat(20000, 1))
    width = 0.5
    # Density: (1/5) / 0.5 for entry 0, 1 / 0.5 for entry 1, over bins of width 0.5.
    at = torch.tensor([[0.3, 0.1]])
    d1 = BinnedDistribution(2, 5).proba_distribution(logits)
    assert d1.log_prob(at).item() == pytest.approx(math.log(0.4) + math.log(2.0), abs=1e-6)
    assert d1.entropy().item() == pytest.approx(math.log(5) + 2 * math.log(width), abs=1e-6)
    a = d.sample().numpy()
    # Entry 1 samples lie within its bin, [-0.25, 0.25], uniformly: mean 0, var 0.5^2 / 12.
    assert np.abs(a[:, 1]).max() <= 0.25
    assert a[:, 1].var() == pytest.approx(0.25 / 12, rel=0.05)
    # Entry 0 over [-1.25, 1.25]: mean 0, var 2.5^2 / 12.
    assert abs(a[:, 0].mean()) < 0.03 and a[:, 0].var() == pytest.approx(6.25 / 12, rel=0.05)
    # The mode of entry 0: a tie goes to the first bin, whose neighbourhood (centres -1
    # and -0.5, equally likely) means -0.75; entry 1's is its bin's centre.
    assert d.mode()[0].tolist() == pytest.approx([-0.75, 0.0], abs=1e-6)
