"""Forward + backward time of the dense R-GCN against PyG's ``RGCNConv``, same run.

A batch of 64 view graphs (7×7 view: 49 nodes, all 14 Table I relations), the paper's
8-layer stack and a single layer. Both sides compute gradients of every parameter and
of the input features; PyG's edge list is built once, outside the timing.

    /work/venv/bin/python mjnav/bench/rgcn.py [--threads 1] [--repeats 20]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch
import torch_geometric
from torch import nn
from torch_geometric.nn import RGCNConv

from learners.networks.rgcn import RGCN
from mjnav.world.graph import edge_list, view_adjacency

BATCH, VIEW, FEATURES = 64, 7, 7


class PygStack(nn.Module):
    """The same stack as ``learners.networks.rgcn.RGCN`` built from ``RGCNConv``."""

    def __init__(self, sizes: list[int], relations: int, bases: int):
        super().__init__()
        self.convs = nn.ModuleList(
            RGCNConv(a, b, num_relations=relations, num_bases=bases, aggr="mean")
            for a, b in zip(sizes[:-1], sizes[1:], strict=True)
        )

    def forward(self, x, edge_index, edge_type):
        for conv in self.convs:
            x = torch.relu(conv(x, edge_index, edge_type))
        return x


def time_ms(step: Callable[[], None], repeats: int) -> tuple[float, float]:
    """Median and minimum wall time of ``step`` in milliseconds, after two warm-up calls."""
    for _ in range(2):
        step()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        step()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times), min(times)


def compare(layers: int, hidden: int, bases: int, repeats: int, shared: bool = False) -> None:
    """Time both stacks; ``shared`` gives ours one (R, N, N) adjacency for the whole batch."""
    adjacency_np = view_adjacency(VIEW)
    relations, nodes = adjacency_np.shape[0], adjacency_np.shape[1]
    batch_adj = np.broadcast_to(adjacency_np, (BATCH, *adjacency_np.shape))
    x = torch.randn(BATCH, nodes, FEATURES, requires_grad=True)
    # Per graph, as after an abstractor's mask; shared is the unmasked view graph.
    dense_adj = torch.from_numpy(
        np.ascontiguousarray(adjacency_np if shared else batch_adj, dtype=np.float32)
    )
    edge_index, edge_type = (torch.from_numpy(a) for a in edge_list(batch_adj))
    ours = RGCN(FEATURES, hidden, relations, num_layers=layers, num_bases=bases)
    theirs = PygStack([FEATURES] + [hidden] * layers, relations, bases)
    x_flat = x.detach().reshape(BATCH * nodes, FEATURES).requires_grad_(True)

    def step_ours() -> None:
        ours.zero_grad(set_to_none=True)
        ours(x, dense_adj).sum().backward()

    def step_pyg() -> None:
        theirs.zero_grad(set_to_none=True)
        theirs(x_flat, edge_index, edge_type).sum().backward()

    ours_med, ours_min = time_ms(step_ours, repeats)
    pyg_med, pyg_min = time_ms(step_pyg, max(3, repeats // 4))
    print(
        f"{layers} layer(s), hidden {hidden}, bases {bases}, "
        f"{'shared' if shared else 'per-graph'} adjacency, {edge_index.shape[1]} edges: "
        f"ours {ours_med:8.2f} ms (min {ours_min:.2f})  PyG {pyg_med:8.2f} ms "
        f"(min {pyg_min:.2f})  speed-up ×{pyg_med / ours_med:.1f}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="mjnav bench rgcn", description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--repeats", type=int, default=20, help="timed calls of ours")
    parser.add_argument("--hidden", type=int, default=64, help="hidden node feature size")
    parser.add_argument("--bases", type=int, default=4, help="basis matrices per layer")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    torch_geometric.backend.use_segment_matmul = False  # not used with bases anyway
    print(f"torch {torch.__version__}, PyG {torch_geometric.__version__}, threads {args.threads}")
    print(f"batch of {BATCH} view graphs ({VIEW}x{VIEW}), forward + backward")
    compare(1, args.hidden, args.bases, args.repeats)
    compare(8, args.hidden, args.bases, args.repeats)
    compare(8, args.hidden, args.bases, args.repeats, shared=True)


if __name__ == "__main__":
    main()
