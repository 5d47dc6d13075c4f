"""Adam with its state created eagerly: shared by the local trainer's workers, plain for
the Ray learner, with one state_dict format.

Every local worker steps the same optimizer on the same shared parameters
(Hogwild-style, as in Mnih et al. 2016): the state is created eagerly and moved to
shared memory before the workers start, so their updates accumulate into one set of
moments. The Ray learner applies every gradient itself and needs no shared memory,
but creates its state the same way (``learner_adam``): a local run resuming a Ray
checkpoint written before the first update must still find a state to share.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import nn


def create_state(optimizer: torch.optim.Adam) -> None:
    """Adam's per-parameter state (step, moments) as zeros, before the first step."""
    for group in optimizer.param_groups:
        for p in group["params"]:
            optimizer.state[p] = {
                "step": torch.zeros(()),
                "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
            }


def learner_adam(
    params: Iterable[nn.Parameter],
    lr: float = 1e-4,
    betas: tuple[float, float] = (0.9, 0.999),
    eps: float = 1e-8,
) -> torch.optim.Adam:
    """A plain Adam whose state_dict has ``SharedAdam``'s format, even before a step
    (``foreach=False`` as in ``SharedAdam``, so the saved param_groups agree)."""
    optimizer = torch.optim.Adam(params, lr=lr, betas=betas, eps=eps, foreach=False)
    create_state(optimizer)
    return optimizer


class SharedAdam(torch.optim.Adam):
    """``torch.optim.Adam`` with eager, shared state (defaults: the paper's settings)."""

    def __init__(
        self,
        params: Iterable[nn.Parameter],
        lr: float = 1e-4,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ):
        # foreach=False: the single-tensor path updates each state tensor in place,
        # which is what keeps them shared.
        super().__init__(params, lr=lr, betas=betas, eps=eps, foreach=False)
        create_state(self)
        self.share_memory()

    def share_memory(self) -> None:
        for state in self.state.values():
            for value in state.values():
                value.share_memory_()

    def parameters(self) -> list[torch.Tensor]:
        """The optimised parameters in construction order (the order workers copy grads in)."""
        return [p for group in self.param_groups for p in group["params"]]

    def load_state_dict(self, state_dict: dict) -> None:  # type: ignore[override]
        """Load a saved state (before the workers start) and share the loaded tensors."""
        super().load_state_dict(state_dict)
        self.share_memory()
