"""The shared Adam: eager shared state, the paper's defaults, Adam's arithmetic."""

from __future__ import annotations

import torch
from torch import nn

from learners.training.shared_adam import SharedAdam


def test_state_is_eager_and_shared_with_the_paper_defaults():
    model = nn.Linear(3, 2)
    optimizer = SharedAdam(model.parameters())
    group = optimizer.param_groups[0]
    assert (group["lr"], group["betas"], group["eps"]) == (1e-4, (0.9, 0.999), 1e-8)
    for p in model.parameters():
        state = optimizer.state[p]
        assert set(state) == {"step", "exp_avg", "exp_avg_sq"}
        assert all(t.is_shared() for t in state.values())


def test_steps_like_torch_adam_and_keeps_state_tensors_in_place():
    torch.manual_seed(0)
    ours, reference = nn.Linear(3, 2), nn.Linear(3, 2)
    reference.load_state_dict(ours.state_dict())
    shared = SharedAdam(ours.parameters(), lr=1e-2)
    plain = torch.optim.Adam(reference.parameters(), lr=1e-2)
    moments = shared.state[ours.weight]["exp_avg"]
    x = torch.randn(8, 3)
    for _ in range(3):
        for model, opt in ((ours, shared), (reference, plain)):
            opt.zero_grad()
            model(x).square().sum().backward()
            opt.step()
    assert torch.allclose(ours.weight, reference.weight, atol=1e-6)
    assert shared.state[ours.weight]["exp_avg"] is moments  # updated in place: still shared


def test_load_state_dict_keeps_state_shared():
    model = nn.Linear(2, 2)
    optimizer = SharedAdam(model.parameters())
    model(torch.ones(1, 2)).sum().backward()
    optimizer.step()
    saved = optimizer.state_dict()
    fresh = SharedAdam(nn.Linear(2, 2).parameters())
    fresh.load_state_dict(saved)
    state = next(iter(fresh.state.values()))
    assert state["step"].item() == 1 and all(t.is_shared() for t in state.values())
