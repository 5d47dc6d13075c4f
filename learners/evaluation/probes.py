"""What a trained team's channel carries and what its abstractor keeps, on grid episodes.

Both probes are ``recorder`` callbacks of ``learners.evaluation.batch.evaluate_batch``.
They watch the same batched episodes as an evaluation, with the same mazes and the
same sampling.

``ChannelProbe`` records, for every decision step and agent:
- as a sender: its symbol, whether the goal is in its view, and the goal's compass
  direction from its cell (the sign of the row and column offsets, 9 values);
- as a receiver: the symbol it received and the move it then took.

Its summary gives:
- the mutual information I(symbol; goal in view) and I(symbol; goal direction) over
  senders not yet on the goal;
- I(received symbol; next move) over receivers not yet on the goal, leaving out each
  episode's first step (the all-zero start message);
- what a robot waiting on the goal could tell: I(symbol; goal cell) over senders on the
  goal, and I(received symbol; next move) over the receivers above whose sender is on
  the goal (it arrived by the step the message was received on, so the message's first
  step may precede the arrival by one);
- each with two nulls, what the estimator reads on the same samples with the pairing
  broken: ``learners.evaluation.stats.permutation_null`` breaks it one sample at a time,
  ``block_permutation_null`` one episode at a time (each episode's symbols beside another
  episode's goal, view or moves), which keeps what samples of one episode share.

``AbstractionProbe`` hooks the graph abstractors. For every observation it counts:
- the edges kept per relation, against the view's full adjacency;
- the nodes removed;
- the nodes kept per tile class (floor, wall, goal, agent, self);
- the edges kept per tile class of their ends (each edge counted at both ends): what the
  abstractor keeps around the goal, the walls and the floor even where no node goes.

It keeps one observation as an example, for the report's picture: the first with the
goal in view and a node removed, or else the first with the goal in view (tile classes,
node mask and kept edges).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from learners.evaluation.batch import StepRecord, evaluate_batch
from learners.evaluation.stats import (
    block_permutation_null,
    entropy,
    mutual_information,
    permutation_null,
)
from mjnav.world.config import NavConfig
from mjnav.world.graph import resolve_relations
from mjnav.world.tiles import N_TILE_CLASSES, Tile

TILE_NAMES = tuple(t.name.lower() for t in Tile)


def goal_direction(positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """int (...,) 0..8: (sign(Δrow) + 1) · 3 + sign(Δcol) + 1 of the goal seen from each
    cell; 4 is on the goal. ``positions`` (..., 2), ``goals`` broadcastable to it."""
    d = np.sign(goals - positions).astype(np.int64)
    return (d[..., 0] + 1) * 3 + d[..., 1] + 1


def _symbols(bits: np.ndarray) -> np.ndarray:
    """(..., bits) 0/1 → int64 symbols, most significant bit first."""
    weights = 1 << np.arange(bits.shape[-1] - 1, -1, -1, dtype=np.int64)
    return (bits.astype(np.int64) * weights).sum(-1)


class ChannelProbe:
    """Sender and receiver samples of the channel (module docstring)."""

    def __init__(self, config: NavConfig):
        if config.comm_bits == 0:
            raise ValueError("ChannelProbe needs a channel: comm_bits is 0")
        self.n = config.n_agents
        self.sent: list[np.ndarray] = []
        self.in_view: list[np.ndarray] = []
        self.direction: list[np.ndarray] = []
        self.received: list[np.ndarray] = []
        self.moves: list[np.ndarray] = []
        self.waiting_sent: list[np.ndarray] = []  # senders on the goal: symbol, goal cell
        self.waiting_cell: list[np.ndarray] = []
        self.from_waiting: list[np.ndarray] = []  # received from a sender on the goal
        # The episode of every sample above: sender, waiting sender and receiver samples.
        self.sent_episode: list[np.ndarray] = []
        self.waiting_episode: list[np.ndarray] = []
        self.received_episode: list[np.ndarray] = []

    def __call__(self, record: StepRecord) -> None:
        if record.outputs[0].message_symbol is None:
            raise ValueError("ChannelProbe: the policy sends no messages")
        for i in range(self.n):
            active = ~record.arrived[:, i]
            symbol = record.outputs[i].message_symbol.numpy()
            seen = (record.obs.tiles[:, i] == Tile.GOAL).any(axis=(1, 2))
            direction = goal_direction(record.positions[:, i], record.goals)
            self.sent.append(symbol[active])
            self.in_view.append(seen[active])
            self.direction.append(direction[active])
            self.sent_episode.append(record.episodes[active])
            cell = record.goals[:, 0].astype(np.int64) * 100_000 + record.goals[:, 1]
            self.waiting_sent.append(symbol[~active])
            self.waiting_cell.append(cell[~active])
            self.waiting_episode.append(record.episodes[~active])
            assert record.obs.messages is not None
            listening = active & (record.steps > 0)
            senders = [j for j in range(self.n) if j != i]  # increasing order without i
            for slot, j in enumerate(senders):
                got = _symbols(record.obs.messages[:, i, slot])
                self.received.append(got[listening])
                self.moves.append(record.moves[listening, i])
                self.from_waiting.append(record.arrived[listening, j])
                self.received_episode.append(record.episodes[listening])

    def summary(self, rng: np.random.Generator, null_draws: int = 20) -> dict[str, Any]:
        sent, in_view = np.concatenate(self.sent), np.concatenate(self.in_view)
        direction = np.concatenate(self.direction)
        received, moves = np.concatenate(self.received), np.concatenate(self.moves)
        waiting_sent = np.concatenate(self.waiting_sent)
        waiting_cell = np.concatenate(self.waiting_cell)
        from_waiting = np.concatenate(self.from_waiting)
        sent_ep = np.concatenate(self.sent_episode)
        waiting_ep = np.concatenate(self.waiting_episode)
        received_ep = np.concatenate(self.received_episode)
        # The episode null draws from a stream of its own, so that the per-sample null's
        # draws are the same as before the episode null existed.
        block_rng = rng.spawn(1)[0]

        def mi(x: np.ndarray, y: np.ndarray, episodes: np.ndarray) -> dict[str, float | None]:
            keys = ("bits", "null_mean", "null_max", "block_null_mean", "block_null_max")
            out: dict[str, float | None] = dict.fromkeys(keys)
            if x.size == 0:  # e.g. no sender reached the goal
                return out
            out["bits"] = mutual_information(x, y)
            out["null_mean"], out["null_max"] = permutation_null(x, y, rng, null_draws)
            block = block_permutation_null(x, y, episodes, block_rng, null_draws)
            if block is not None:  # None: the samples come from one episode
                out["block_null_mean"], out["block_null_max"] = block
            return out

        return {
            "samples_sent": int(sent.size),
            "samples_received": int(received.size),
            "symbols_used": int(np.unique(sent).size),
            "symbol_entropy": entropy(sent),
            "goal_in_view_rate": float(in_view.mean()),
            "mi_symbol_goal_in_view": mi(sent, in_view, sent_ep),
            "mi_symbol_goal_direction": mi(sent, direction, sent_ep),
            "mi_received_next_move": mi(received, moves, received_ep),
            "samples_waiting_sent": int(waiting_sent.size),
            "samples_from_waiting": int(from_waiting.sum()),
            "mi_waiting_symbol_goal_cell": mi(waiting_sent, waiting_cell, waiting_ep),
            "mi_from_waiting_next_move": mi(
                received[from_waiting], moves[from_waiting], received_ep[from_waiting]
            ),
            "move_entropy": entropy(moves),
        }


class AbstractionProbe:
    """Counts of what the graph abstractors keep (module docstring); a context manager
    that hooks every distinct ``perception.abstractor`` of ``policies``."""

    def __init__(self, policies: Sequence[nn.Module], config: NavConfig, relations: Any):
        self.relations = resolve_relations(relations)
        # the set's name where it has one: a star set's relations alone do not say its graph
        self.relation_set = relations if isinstance(relations, str) else list(self.relations)
        r, n = len(self.relations), config.view**2
        self.kept_edges = np.zeros(r)
        self.total_edges = np.zeros(r)
        self.removed = np.zeros(n + 1, np.int64)  # histogram of nodes removed per view
        self.kept_nodes = np.zeros(N_TILE_CLASSES)
        self.seen_nodes = np.zeros(N_TILE_CLASSES)
        self.kept_incident = np.zeros(N_TILE_CLASSES)  # edge ends at a node of each class
        self.all_incident = np.zeros(N_TILE_CLASSES)
        self.example: dict[str, Any] | None = None
        self._hooks: list[Any] = []
        found = [getattr(getattr(p, "perception", None), "abstractor", None) for p in policies]
        modules = {id(m): m for m in found if m is not None}
        if not modules:
            raise ValueError("AbstractionProbe: the policies have no graph abstractor")
        self._modules = list(modules.values())

    def __enter__(self) -> AbstractionProbe:
        self._hooks = [m.register_forward_hook(self._hook) for m in self._modules]
        return self

    def __exit__(self, *exc: object) -> None:
        for h in self._hooks:
            h.remove()
        self._hooks = []

    def __call__(self, record: StepRecord) -> None:
        """The hooks do the counting; a recorder only needs to exist for the loop."""

    def _hook(self, module: nn.Module, args: tuple[Any, ...], graph: Any) -> None:
        adjacency, features = args[1], args[2]
        batch = features.shape[0]
        classes = features[..., :N_TILE_CLASSES].argmax(-1).numpy()
        mask = graph.node_mask.detach().numpy() > 0.5
        full = adjacency.sum((-1, -2)).numpy()
        self.total_edges += full * batch
        if graph.edges is None:
            kept = adjacency.expand(batch, *adjacency.shape[-3:])
        else:
            kept = graph.edges.dense().detach()
        self.kept_edges += kept.sum((0, 2, 3)).numpy()
        # Each edge counted at both its ends, by the end's tile class.
        incident = (kept.sum((1, 3)) + kept.sum((1, 2))).numpy()  # (batch, N)
        possible = (adjacency.sum((0, 2)) + adjacency.sum((0, 1))).numpy()  # (N,)
        self.kept_incident += np.bincount(
            classes.reshape(-1), incident.reshape(-1), minlength=N_TILE_CLASSES
        )
        self.all_incident += np.bincount(
            classes.reshape(-1),
            np.broadcast_to(possible, classes.shape).reshape(-1),
            minlength=N_TILE_CLASSES,
        )
        removed = mask.shape[1] - mask.sum(1)
        self.removed += np.bincount(removed, minlength=self.removed.size)
        self.kept_nodes += np.bincount(classes[mask], minlength=N_TILE_CLASSES)
        self.seen_nodes += np.bincount(classes.reshape(-1), minlength=N_TILE_CLASSES)
        # The example: the first view with the goal in it, replaced once by the first
        # such view with a node removed, if one comes.
        if self.example is None or not self.example["removed"]:
            goal = (classes == Tile.GOAL).any(1)
            candidates = np.flatnonzero(goal & (removed > 0))
            if candidates.size == 0 and self.example is None:
                candidates = np.flatnonzero(goal)
            if candidates.size:
                b = int(candidates[0])
                r, i, j = np.nonzero(kept[b].numpy() > 0.5)
                self.example = {
                    "classes": classes[b].tolist(),
                    "node_mask": mask[b].astype(int).tolist(),
                    "edges": np.stack([r, i, j], 1).tolist(),
                    "removed": int(removed[b]),
                }

    def summary(self) -> dict[str, Any]:
        views = int(self.removed.sum())
        if views == 0:
            raise ValueError("AbstractionProbe saw no observation")
        counts = np.arange(self.removed.size)
        return {
            "observations": views,
            "relations": list(self.relations),
            "relation_set": self.relation_set,
            "edges_kept_fraction": dict(
                zip(self.relations, (self.kept_edges / self.total_edges).tolist(), strict=True)
            ),
            "edges_kept_overall": float(self.kept_edges.sum() / self.total_edges.sum()),
            "nodes_removed_mean": float((counts * self.removed).sum() / views),
            "nodes_removed_histogram": self.removed.tolist(),
            "nodes_kept_fraction": {
                name: (float(k / s) if s else None)
                for name, k, s in zip(TILE_NAMES, self.kept_nodes, self.seen_nodes, strict=True)
            },
            "nodes_seen": dict(zip(TILE_NAMES, self.seen_nodes.astype(int).tolist(), strict=True)),
            "edges_kept_by_class": {
                name: (float(k / a) if a else None)
                for name, k, a in zip(
                    TILE_NAMES, self.kept_incident, self.all_incident, strict=True
                )
            },
            "example": self.example,
        }


def probe_policies(
    models: nn.ModuleList,
    policy: Any,
    config: NavConfig,
    episodes: int,
    seed: int,
    train_seed: int,
    channel: bool = True,
    abstraction: bool = True,
) -> dict[str, Any]:
    """Play ``episodes`` grid episodes (seeds ``seed`` on) with a trained team and return
    the probes' summaries. ``policy`` is its ``PolicyConfig``; a probe the policy cannot
    have (no channel, no MLP abstractor) is None."""
    talk = ChannelProbe(config) if channel and config.comm_bits > 0 else None
    keep = None
    if abstraction and policy.abstractor == "mlp" and policy.encoder != "flat":
        keep = AbstractionProbe(list(models), config, policy.relations)
    probes = [p for p in (talk, keep) if p is not None]

    def record(step: StepRecord) -> None:
        for p in probes:
            p(step)

    generator = torch.Generator().manual_seed(train_seed)
    if keep is not None:
        with keep:
            evaluate_batch(models, config, episodes, seed, generator=generator, recorder=record)
    elif talk is not None:
        evaluate_batch(models, config, episodes, seed, generator=generator, recorder=record)
    rng = np.random.default_rng(seed)
    return {
        "episodes": episodes,
        "channel": None if talk is None else talk.summary(rng),
        "abstraction": None if keep is None else keep.summary(),
    }
