"""Straight-through Gumbel-softmax and the message bit code."""

from __future__ import annotations

import pytest
import torch

from learners.networks.gumbel import (
    binary_gumbel_st,
    bit_table,
    bits_to_symbols,
    gumbel_softmax_st,
    straight_through,
    symbols_to_bits,
)

torch.set_num_threads(1)


def test_sample_is_one_hot_with_the_soft_gradient():
    logits = torch.randn(5, 6, requires_grad=True)
    sample = gumbel_softmax_st(logits, tau=0.5, generator=torch.Generator().manual_seed(0))
    assert torch.equal(sample.sum(-1), torch.ones(5))
    assert set(sample.detach().unique().tolist()) <= {0.0, 1.0}
    (sample * torch.arange(6.0)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_straight_through_forward_is_the_argmax_and_backward_the_identity():
    soft = torch.tensor([[0.2, 0.5, 0.3]], requires_grad=True)
    hard = straight_through(soft)
    assert torch.equal(hard.detach(), torch.tensor([[0.0, 1.0, 0.0]]))
    hard.sum().backward()
    assert torch.equal(soft.grad, torch.ones(1, 3))


def test_frequencies_follow_the_softmax():
    logits = torch.log(torch.tensor([0.1, 0.3, 0.6])).expand(20000, 3)
    sample = gumbel_softmax_st(logits, generator=torch.Generator().manual_seed(1))
    assert torch.allclose(sample.mean(0), torch.tensor([0.1, 0.3, 0.6]), atol=0.015)


def test_binary_sampler_is_the_two_class_gumbel_softmax():
    scores = torch.tensor([-1.0, 0.0, 2.0]).expand(20000, 3).clone().requires_grad_(True)
    keep = binary_gumbel_st(scores, tau=0.7, generator=torch.Generator().manual_seed(2))
    assert set(keep.detach().unique().tolist()) <= {0.0, 1.0}
    assert torch.allclose(keep.mean(0), torch.sigmoid(scores[0]), atol=0.015)
    two_class = torch.stack([scores, torch.zeros_like(scores)], -1)
    reference = gumbel_softmax_st(two_class, generator=torch.Generator().manual_seed(3))[..., 0]
    assert torch.allclose(reference.mean(0), keep.mean(0), atol=0.02)
    keep.sum().backward()
    assert torch.all(scores.grad >= 0) and scores.grad.sum() > 0


def test_a_generator_makes_samples_reproducible():
    logits = torch.zeros(4, 8)
    a = gumbel_softmax_st(logits, generator=torch.Generator().manual_seed(7))
    b = gumbel_softmax_st(logits, generator=torch.Generator().manual_seed(7))
    assert torch.equal(a, b)


def test_bad_temperature_is_rejected():
    with pytest.raises(ValueError, match="tau"):
        gumbel_softmax_st(torch.zeros(2), tau=0.0)


def test_bit_code_round_trips_every_symbol():
    table = bit_table(6)
    assert table.shape == (64, 6)
    assert table[5].tolist() == [0, 0, 0, 1, 0, 1]  # most significant bit first
    one_hot = torch.eye(64)
    assert torch.equal(bits_to_symbols(symbols_to_bits(one_hot, table)), torch.arange(64))


@pytest.mark.parametrize("bits", [0, 17, True])
def test_bit_table_rejects_bad_sizes(bits):
    with pytest.raises(ValueError, match="bits"):
        bit_table(bits)
