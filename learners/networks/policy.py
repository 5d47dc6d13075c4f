"""Per-agent policies: perception, then separate physical and communication networks.

Each agent owns one ``AgentPolicy`` (independent parameters, as in the paper)::

    ObservationBatch ─► perception: GraphEncoder (R-GCN → abstractor → R-GCN → readout,
                        see ``learners.networks.abstractors``) or FlatEncoder (MLP on the tiles)
                     ─► inputs = readout ⊕ arrived flag ⊕ received bits ⊕ position
                                 ⊕ told flag and goal cell (with ``goal_known_by``)
                                 (⊕ agent id ⊕ previous move, when configured;
                                  normalised per feature with ``input_norm``)
                     ├► physical network:      torso ─► GRU ─► 4 move logits, V
                     └► communication network: torso ─► GRU ─► 2^bits symbol logits, V

The paper uses "two separate network policies for the physical and communication
actions"; here they are separate from the torso on (``separate_networks``, the
default) and share the agent's perception: the R-GCN stack is most of a step's
compute (with the flat encoder instead, training ran 6× faster than with 8 R-GCN
layers and no abstraction), so a second copy would nearly halve the training rate for
a network that reads the same view. ``separate_networks=False`` gives one torso and
GRU with two heads.

The core is feed-forward by default (``core="none"``), as in the paper. A GRU core
(``core="gru"``) gives the agent a memory, which a 7×7 view of a 15×15 maze would seem
to need, but under A3C it stopped learning: on the paper setting the flat encoder with
a GRU stayed at the uniform move entropy for 1M decision steps (whatever t_max, learning
rate or backpropagation through time), where the same encoder feed-forward learnt
(results/learning_probes.md, probes 18–23).
With separate networks each has its own GRU; the recurrent state is their
concatenation, (B, 2·core_size), so callers carry one tensor.

The arrived flag: an agent on the goal waits there (its moves are ignored) and sees
itself, not the goal, in the centre of its view; the flag (it knows it was paid
``reward_goal``) tells its critics it has arrived.

Messages: the message head samples a symbol with the hard straight-through
Gumbel-softmax and maps it to the env's bit vector (``learners.networks.gumbel``): 0/1 in the
forward pass, the relaxed gradient in the backward pass. ``relay`` carries those bits to
a receiver through whatever the channel did, so a receiver's loss reaches the sender.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from learners.networks.abstractors import ABSTRACTORS, AbstractedGraph, make_abstractor
from learners.networks.gumbel import bit_table, gumbel_softmax_st, straight_through, symbols_to_bits
from learners.networks.noise import Noise, categorical
from learners.networks.normalization import RunningNorm
from learners.networks.observations import GOAL_FEATURES, N_MOVES, ObservationBatch
from learners.networks.random_masks import (
    MLP_EDGE_KEEP,
    MLP_NODE_KEEP,
    MaskControl,
    RandomAbstractor,
    check_rates,
)
from learners.networks.rgcn import RGCN
from mjnav.world.config import MAX_COMM_BITS, ConfigError, check
from mjnav.world.graph import is_star, resolve_relations, view_adjacency
from mjnav.world.tiles import N_TILE_CLASSES

CORES = ("gru", "none")
ENCODERS = ("rgcn", "flat")
READOUTS = ("flat", "pool")
#: Widest message a policy can send: its communication head has one logit per message,
#: 2^bits of them (65,536 at 16), so it stops short of the env's ``MAX_COMM_BITS``, which
#: only bounds the setting.
MAX_MESSAGE_BITS = min(16, MAX_COMM_BITS)


@dataclass(frozen=True)
class PolicyConfig:
    """Architecture of one agent's policy (all agents share the architecture, not weights)."""

    view: int = 7
    """Side of the tile view; the graph has view² nodes."""
    relations: str | tuple[str, ...] = "all14"
    """Table I relations of the graph: a set name of ``mjnav.world.graph`` or a tuple of names."""
    n_agents: int = 2
    """Agents in the env; a receiver reads n_agents - 1 messages."""
    comm_bits: int = 0
    """Bits per message; 0 disables the message actor-critic."""
    observe_position: bool = False
    """Whether observations carry the agent's own position (fed to the torso)."""
    goal_known_by: tuple[int, ...] = ()
    """The env's robots told the goal's cell; when not empty every agent's torso reads a
    told flag and the cell (``ObservationBatch.goal``), zeros for the robots not told."""
    hidden: int = 32
    """Width of every R-GCN layer."""
    encoder_layers: int = 8
    """R-GCN layers before the abstractor (the paper's 8)."""
    post_layers: int = 1
    """R-GCN layers on the abstracted graph (0 skips them)."""
    num_bases: int = 4
    """Basis matrices per R-GCN layer."""
    abstractor: str = "mlp"
    """Graph abstractor: ``none``, ``mlp``, ``rgae`` or ``random``
    (``learners.networks.abstractors``)."""
    abstract_first: bool = False
    """Abstract, then encode (``mlp`` only): the MLP scores the edges from the input
    features (one per-node layer, no message passing), and the R-GCN encoder runs on the
    kept graph only, removed nodes' features zeroed and their edges gone, so nothing of
    a removed node reaches the readout. False: the paper's order, the encoder on the
    full graph, the mask after it."""
    random_keep: float = MLP_EDGE_KEEP
    """``abstractor = "random"``: expected fraction of a view's edges kept
    (``learners.networks.random_masks.RandomAbstractor``); the default is the 8M MLP
    policies' measured rate."""
    random_node_keep: float = MLP_NODE_KEEP
    """``abstractor = "random"``: probability that a node other than the agent's is kept."""
    core: str = "none"
    """Recurrent core: ``none`` (feed-forward, the paper's) or ``gru`` (see the module
    docstring for why it is not the default)."""
    core_size: int = 128
    """Width of the torso and of the GRU state."""
    head_hidden: int = 64
    """Hidden width of each actor-critic head."""
    message_tau: float = 1.0
    """Temperature of the message Gumbel-softmax's backward relaxation."""
    encoder: str = "rgcn"
    """Perception: ``rgcn`` (the paper's graph pipeline) or ``flat`` (an MLP over the
    one-hot tiles, no graph: the unstructured baseline the paper argues against)."""
    readout: str = "flat"
    """Graph readout: ``flat`` (every node's state in view order, removed nodes zeroed)
    or ``pool`` (own node ⊕ mean over the kept nodes)."""
    residual: bool = True
    """Skip connections in the R-GCN stacks (``learners.networks.rgcn.RGCN``)."""
    readout_tiles: bool = False
    """Add each node's one-hot tile to its state in the graph readout (a jumping-knowledge
    readout, Xu et al. 2018, with the input as layer 0): removed nodes stay zeroed, so
    the abstractor still decides what the policy sees."""
    norm: bool = False
    """LayerNorm of the node states after every R-GCN layer (``learners.networks.rgcn.RGCN``): for
    deep stacks, whose residual sums otherwise grow (8 layers: mean |h| 5.9 at
    initialisation). Off by default: with it, the 1-layer CI learning task
    (``tests/learners/training/test_learning.py``) ended at team success 0.25, under the bar
    (untrained 0.11 + 0.15) that the stack without it clears."""
    separate_networks: bool = True
    """Separate torso and GRU for the physical and the communication actions (the paper's)."""
    flat_hidden: int = 256
    """Width of the ``flat`` encoder's hidden layer."""
    observe_last_move: bool = False
    """Feed the agent's previous move (one-hot, zeros at an episode's start) to its
    torso. A feed-forward policy cannot otherwise tell which way it was going, so it
    cannot keep a heading through a corridor or avoid stepping back; with it, the flat
    encoder's held-out team success doubled and its timeouts fell by more than half
    (results/learning_probes.md, probes 32–33). Not in the paper, whose inputs are the
    view graph and the messages."""
    input_norm: bool = False
    """Normalise the torso input (readout ⊕ received bits ⊕ flags) per feature with running
    statistics (``learners.networks.normalization.RunningNorm``). In the one-step
    signalling game (``mjnav bench signal``) the pipeline without it stayed at chance
    and with it learned the code; see that module for why. Not in the paper."""
    share_parameters: bool = False
    """One network for every agent, told apart by a one-hot agent id among its inputs
    (execution stays decentralised: each agent still acts on its own observation and
    the messages). ``learners.networks.team.team_step`` then runs the whole team as one batch.
    False gives the paper's independent per-agent networks."""

    def __post_init__(self) -> None:
        for name, choices in (
            ("abstractor", (*ABSTRACTORS, "random")),
            ("core", CORES),
            ("encoder", ENCODERS),
            ("readout", READOUTS),
        ):
            check(getattr(self, name) in choices, name, getattr(self, name), f"one of {choices}")
        check(
            self.encoder != "flat" or self.abstractor == "none",
            "abstractor",
            self.abstractor,
            "'none' with encoder='flat' (the other abstractors need the graph)",
        )
        check(
            0 <= self.comm_bits <= MAX_MESSAGE_BITS,
            "comm_bits",
            self.comm_bits,
            f"0..{MAX_MESSAGE_BITS} (2^bits symbols)",
        )
        check(self.view >= 1 and self.view % 2 == 1, "view", self.view, "an odd positive integer")
        resolve_relations(self.relations)
        check(
            not (is_star(self.relations) and self.abstractor in ("mlp", "random")),
            "abstractor",
            self.abstractor,
            f"'none' or 'rgae' with relations={self.relations!r}: every edge of a star touches "
            "the agent's node, whose edges an edge abstractor keeps unscored, so it would score "
            "nothing and remove every other node",
        )
        self._check_abstraction_controls()

    def _check_abstraction_controls(self) -> None:
        check(
            not self.abstract_first or (self.abstractor == "mlp" and self.encoder == "rgcn"),
            "abstract_first",
            self.abstract_first,
            f"false unless abstractor='mlp' with encoder='rgcn' (got abstractor={self.abstractor!r})",
        )
        if self.abstractor == "random":
            try:
                check_rates(self.random_keep, self.random_node_keep)
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            return
        for name, default in (("random_keep", MLP_EDGE_KEEP), ("random_node_keep", MLP_NODE_KEEP)):
            check(
                getattr(self, name) == default,
                name,
                getattr(self, name),
                f"the default {default} unless abstractor='random' (only it reads it)",
            )

    @property
    def has_channel(self) -> bool:
        return self.comm_bits > 0 and self.n_agents > 1

    @property
    def observes_goal(self) -> bool:
        return len(self.goal_known_by) > 0

    @property
    def networks(self) -> int:
        """How many torso + core stacks an agent has (2 with separate message networks)."""
        return 2 if self.comm_bits > 0 and self.separate_networks else 1


class GraphEncoder(nn.Module):
    """Node features → readout (batch, out_channels) and the abstraction loss.

    The paper's order (the default): the R-GCN encoder on the full view graph, the
    abstractor on its node states, the post layers on the kept graph. With
    ``abstract_first`` the abstractor scores a per-node embedding of the input features
    and the encoder runs on the kept graph (``PolicyConfig.abstract_first``). Between the
    abstractor and what reads its graph sits ``mask`` (``learners.networks.random_masks.
    MaskControl``): the abstractor's graph as it is unless an evaluation asks for another
    mask (``set_mask_mode``).
    """

    def __init__(self, config: PolicyConfig):
        super().__init__()
        adjacency = view_adjacency(config.view, config.relations).astype(np.float32)
        self.register_buffer("adjacency", torch.from_numpy(adjacency), persistent=False)
        r, n = adjacency.shape[0], adjacency.shape[1]
        features = N_TILE_CLASSES + 2
        self.encoder = RGCN(
            features,
            config.hidden,
            r,
            config.encoder_layers,
            config.num_bases,
            residual=config.residual,
            norm=config.norm,
        )
        options = {"latent": max(1, config.hidden // 2)} if config.abstractor == "rgae" else {}
        self.abstract_first = config.abstract_first
        # abstract-first: the scorer reads each node's own features, embedded to the
        # encoder's width; no message passing, so no removed node's features reach a kept one
        self.embed = (
            nn.Sequential(nn.Linear(features, config.hidden), nn.ReLU())
            if config.abstract_first
            else None
        )
        self.abstractor: nn.Module
        if config.abstractor == "random":
            self.abstractor = RandomAbstractor(
                config.hidden, r, config.random_keep, config.random_node_keep
            )
        else:
            self.abstractor = make_abstractor(
                config.abstractor, config.hidden, r, N_TILE_CLASSES, **options
            )
        self.mask = MaskControl(config.abstractor == "mlp", resolve_relations(config.relations))
        d = self.abstractor.out_channels
        self.post = None
        if config.post_layers > 0:
            self.post = RGCN(
                d,
                d,
                r,
                config.post_layers,
                min(config.num_bases, r),
                residual=config.residual,
                norm=config.norm,
            )
        self.readout = config.readout
        self.tiles = N_TILE_CLASSES if config.readout_tiles else 0
        width = d + self.tiles
        self.out_channels = n * width if config.readout == "flat" else 2 * width

    def forward(self, features: Tensor, generator: Noise = None) -> tuple[Tensor, Tensor]:
        """(batch, N, F) features → readout (batch, out_channels) and the abstraction loss."""
        if self.embed is not None:
            scored = self.abstractor(self.embed(features), self.adjacency, features, generator)
            graph = self.mask(scored, self.adjacency)
            return self.encode_kept(features, graph), graph.loss
        h = self.encoder(features, self.adjacency)
        graph = self.mask(self.abstractor(h, self.adjacency, features, generator), self.adjacency)
        kept = graph.edges if graph.edges is not None else graph.adjacency
        z = graph.nodes if self.post is None else self.post(graph.nodes, kept)
        return self.read(z, features, graph.node_mask), graph.loss

    def encode_kept(self, features: Tensor, graph: AbstractedGraph) -> Tensor:
        """Abstract-first: the encoder and the post layers on ``graph``'s kept graph, the
        removed nodes' features zeroed (with no edge left, a removed node neither sends
        nor receives messages), then the readout."""
        kept = graph.edges if graph.edges is not None else graph.adjacency
        mask = graph.node_mask
        z = self.encoder(features * mask.unsqueeze(-1), kept)
        z = z if self.post is None else self.post(z, kept)
        return self.read(z, features, mask)

    def read(self, z: Tensor, features: Tensor, node_mask: Tensor) -> Tensor:
        """The readout of node states z (batch, N, d), removed nodes zeroed."""
        mask = node_mask.unsqueeze(-1)
        if self.tiles:
            z = torch.cat([z, features[..., : self.tiles]], dim=-1)
        z = z * mask  # removed nodes carry nothing to the readout
        if self.readout == "flat":
            return z.flatten(1)
        pooled = z.sum(1) / mask.sum(1).clamp_min(1.0)
        return torch.cat([z[:, z.shape[1] // 2], pooled], dim=-1)


class FlatEncoder(nn.Module):
    """One-hot tiles → an MLP hidden layer (batch, flat_hidden): no graph, no abstraction."""

    def __init__(self, config: PolicyConfig):
        super().__init__()
        self.classes = N_TILE_CLASSES
        inputs = config.view * config.view * N_TILE_CLASSES
        self.body = nn.Sequential(nn.Linear(inputs, config.flat_hidden), nn.ReLU())
        self.out_channels = config.flat_hidden

    def forward(self, features: Tensor, generator: Noise = None) -> tuple[Tensor, Tensor]:
        onehot = features[..., : self.classes].flatten(1)
        return self.body(onehot), features.new_zeros(())


class ActorCritic(nn.Module):
    """One actor-critic head: a hidden layer, then policy logits and a state value."""

    def __init__(self, in_features: int, n_actions: int, hidden: int):
        super().__init__()
        self.n_actions = n_actions
        self.body = nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU())
        self.policy = nn.Linear(hidden, n_actions)
        self.value = nn.Linear(hidden, 1)
        # Near-uniform initial policies, as is usual for actor-critics.
        nn.init.normal_(self.policy.weight, std=0.01)
        nn.init.zeros_(self.policy.bias)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        z = self.body(x)
        return self.policy(z), self.value(z).squeeze(-1)


@dataclass(frozen=True)
class PolicyOutput:
    """One step of one agent's policy for a batch."""

    move_logits: Tensor
    """(B, 4) logits of the physical action."""
    move_value: Tensor
    """(B,) critic of the physical actor-critic."""
    hidden: Tensor | None
    """(B, networks·core_size) new recurrent state, or None without a core."""
    abstraction_loss: Tensor
    """Scalar loss of the graph abstractor (unweighted)."""
    message_logits: Tensor | None = None
    """(B, 2^bits) logits of the message symbol, or None without a channel."""
    message_value: Tensor | None = None
    """(B,) critic of the message actor-critic."""
    message_symbol: Tensor | None = None
    """int64 (B,) sampled symbol."""
    message_bits: Tensor | None = None
    """(B, bits) the symbol's bits, 0/1 forward, straight-through backward."""
    counterfactual_move_logits: Tensor | None = None
    """(B, 4) the move logits with the received messages of another row of the same
    agent (``shuffle_within``), no gradient (``AgentPolicy.listening``, in training with
    gradients); None otherwise."""
    listening_move_logits: Tensor | None = None
    """(B, 4) ``move_logits`` recomputed with the received bits detached, so that the
    listening bonus trains the receiver and not, through the straight-through bits, the
    sender; set with ``counterfactual_move_logits``."""


class Trunk(nn.Module):
    """Torso (Linear + ReLU), optional GRU cell, then one actor-critic head per action set."""

    def __init__(self, inputs: int, config: PolicyConfig, heads: Sequence[int]):
        super().__init__()
        self.torso = nn.Sequential(nn.Linear(inputs, config.core_size), nn.ReLU())
        self.core = nn.GRUCell(config.core_size, config.core_size) if config.core == "gru" else None
        self.heads = nn.ModuleList(
            ActorCritic(config.core_size, a, config.head_hidden) for a in heads
        )

    def forward(
        self, x: Tensor, hidden: Tensor | None
    ) -> tuple[list[tuple[Tensor, Tensor]], Tensor | None]:
        x = self.torso(x)
        if self.core is not None:
            hidden = self.core(x, hidden if hidden is not None else x.new_zeros(x.shape))
            x = hidden
        return [head(x) for head in self.heads], hidden


class AgentPolicy(nn.Module):
    """One agent's network (see the module docstring)."""

    def __init__(self, config: PolicyConfig):
        super().__init__()
        self.config = config
        self.greedy = False  # eval mode: the most likely message symbol (set_greedy)
        # training: also the moves with shuffled received messages (A3CConfig.listening_coef)
        self.listening = False
        self.perception = FlatEncoder(config) if config.encoder == "flat" else GraphEncoder(config)
        inputs = self.perception.out_channels + 1  # + arrived flag
        if config.has_channel:
            inputs += (config.n_agents - 1) * config.comm_bits
        if config.observe_position:
            inputs += 2
        if config.observes_goal:
            inputs += GOAL_FEATURES
        if config.share_parameters:
            inputs += config.n_agents
        if config.observe_last_move:
            inputs += N_MOVES
        self.input_norm = RunningNorm(inputs) if config.input_norm else None
        symbols = 2**config.comm_bits
        if config.networks == 2:
            self.trunks = nn.ModuleList(
                [Trunk(inputs, config, [N_MOVES]), Trunk(inputs, config, [symbols])]
            )
        else:
            heads = [N_MOVES] + ([symbols] if config.comm_bits > 0 else [])
            self.trunks = nn.ModuleList([Trunk(inputs, config, heads)])
        if config.comm_bits > 0:
            self.register_buffer("bit_table", bit_table(config.comm_bits), persistent=False)

    @property
    def move_head(self) -> ActorCritic:
        return self.trunks[0].heads[0]

    @property
    def message_head(self) -> ActorCritic | None:
        if self.config.comm_bits == 0:
            return None
        return self.trunks[-1].heads[-1]

    def initial_state(self, batch: int) -> Tensor | None:
        """Zero recurrent state (batch, networks·core_size), or None without a core."""
        if self.config.core == "none":
            return None
        return torch.zeros(batch, self.config.networks * self.config.core_size)

    def _inputs(self, obs: ObservationBatch, messages: Tensor | None, readout: Tensor) -> Tensor:
        arrived = obs.arrived if obs.arrived is not None else readout.new_zeros(len(obs), 1)
        parts = [readout, arrived]
        if self.config.has_channel:
            received = obs.messages if messages is None else messages
            if received is None:
                raise ValueError("the policy has a channel but got no received messages")
            parts.append(received)
        if self.config.observe_position:
            if obs.position is None:
                raise ValueError("the policy observes position but the batch has none")
            parts.append(obs.position)
        if self.config.observes_goal:
            if obs.goal is None:
                raise ValueError("the policy observes the goal's cell but the batch has none")
            parts.append(obs.goal)
        if self.config.share_parameters:
            if obs.agent is None:
                raise ValueError("a shared policy needs the agent id (ObservationBatch.agent)")
            parts.append(obs.agent)
        if self.config.observe_last_move:  # None: no move yet, as at an episode's start
            last = (
                obs.last_move if obs.last_move is not None else readout.new_zeros(len(obs), N_MOVES)
            )
            parts.append(last)
        return torch.cat(parts, dim=-1)

    def forward(
        self,
        obs: ObservationBatch,
        hidden: Tensor | None = None,
        messages: Tensor | None = None,
        generator: Noise = None,
    ) -> PolicyOutput:
        """One step for a batch.

        Args:
            obs: the batch from ``learners.networks.observations.observation_tensors``.
            hidden: recurrent state; None starts from zeros.
            messages: (B, (N-1)·bits) received bits overriding ``obs.messages``, e.g. the
                differentiable output of ``relay``.
            generator: drives the abstractor's and the message's Gumbel noise.
        """
        readout, abstraction_loss = self.perception(obs.features, generator)
        return self.decide(obs, readout, abstraction_loss, hidden, messages, generator)

    def decide(
        self,
        obs: ObservationBatch,
        readout: Tensor,
        abstraction_loss: Tensor,
        hidden: Tensor | None = None,
        messages: Tensor | None = None,
        generator: Noise = None,
    ) -> PolicyOutput:
        """The step after perception: ``forward`` is ``decide`` of ``perception``'s
        ``(readout, abstraction_loss)`` for ``obs.features``. Split so that a replay can
        run the perception of many steps as one batch (it reads no recurrent state and
        no message) and then decide step by step (``learners.training.ppo``)."""
        x = self._inputs(obs, messages, readout)
        if self.input_norm is not None:
            x = self.input_norm(x)
        states = [None] * len(self.trunks) if hidden is None else hidden.chunk(len(self.trunks), -1)
        heads, new_states = [], []
        for trunk, state in zip(self.trunks, states, strict=True):
            out, state = trunk(x, state)
            heads += out
            new_states.append(state)
        new_hidden = None if self.config.core == "none" else torch.cat(new_states, -1)
        (move_logits, move_value) = heads[0]
        out = PolicyOutput(move_logits, move_value, new_hidden, abstraction_loss)
        if self.config.comm_bits == 0:
            return out
        listening: tuple[Tensor | None, Tensor | None] = (None, None)
        if self.listening and self.training and self.config.has_channel and torch.is_grad_enabled():
            listening = self.listening_moves(x, readout.shape[-1], states[0], obs.agent, generator)
        message_logits, message_value = heads[-1]
        if self.training or not self.greedy:
            one_hot = gumbel_softmax_st(message_logits, self.config.message_tau, generator)
        else:  # greedy symbol, still differentiable straight-through
            one_hot = straight_through(torch.softmax(message_logits, dim=-1))
        return PolicyOutput(
            move_logits,
            move_value,
            new_hidden,
            abstraction_loss,
            message_logits,
            message_value,
            one_hot.argmax(-1),
            symbols_to_bits(one_hot, self.bit_table),
            *listening,
        )

    def listening_moves(
        self,
        x: Tensor,
        readout: int,
        state: Tensor | None,
        agent: Tensor | None,
        generator: torch.Generator | None,
    ) -> tuple[Tensor, Tensor]:
        """The listening bonus's two move policies from the torso input ``x``: the
        counterfactual (each row's received bits taken from another row of the same
        agent, ``shuffle_within``; no gradient) and the real moves with the received bits
        detached (the bonus's gradient then reaches the receiver's network, not the
        sender's message head through the straight-through bits). ``x`` may already be
        normalised: a per-feature affine map commutes with permuting a column's rows.
        The received bits sit after the readout and the arrived flag (``_inputs``).
        ``agent`` (B, n_agents) one-hot groups the rows of a shared policy's team
        batch; None: every row is the same agent."""
        start = readout + 1
        stop = start + (self.config.n_agents - 1) * self.config.comm_bits
        labels = None if agent is None else agent.argmax(-1)
        order = shuffle_within(labels, x.shape[0], generator)
        with torch.no_grad():
            shuffled = x.clone()
            shuffled[:, start:stop] = x[order, start:stop]
            counterfactual = self.trunks[0](shuffled, state)[0][0][0]
        bits = x[:, start:stop].detach()
        detached = torch.cat([x[:, :start], bits, x[:, stop:]], dim=-1)
        return counterfactual, self.trunks[0](detached, state)[0][0][0]


def shuffle_within(labels: Tensor | None, rows: int, generator: Noise = None) -> Tensor:
    """int64 (rows,) an order in which every row takes another row of its group: a random
    cycle through each group's rows (``labels`` (rows,), None: one group), so that no
    row keeps its own and a row alone in its group is the only one kept. Row ``i`` reads
    row ``order[i]``."""
    if labels is None:
        labels = torch.zeros(rows, dtype=torch.int64)
    if labels.shape != (rows,):
        raise ValueError(f"expected labels of shape ({rows},), got {tuple(labels.shape)}")
    order = torch.arange(rows)
    for label in torch.unique(labels):
        members = (labels == label).nonzero().squeeze(1)
        if len(members) < 2:
            continue
        cycle = members[torch.randperm(len(members), generator=generator)]
        order[cycle] = cycle.roll(1)
    return order


def set_listening(policies: nn.Module | Sequence[nn.Module], listening: bool) -> None:
    """Make every ``AgentPolicy`` in ``policies`` also compute, in training mode with
    gradients, the listening bonus's move policies (``PolicyOutput.counterfactual_move_logits``
    and ``listening_move_logits``)."""
    modules = [policies] if isinstance(policies, nn.Module) else list(policies)
    for module in modules:
        for part in module.modules():
            if isinstance(part, AgentPolicy):
                part.listening = listening


def set_greedy(policies: nn.Module | Sequence[nn.Module], greedy: bool) -> None:
    """Choose how the policies' sampled parts other than the move behave in eval mode.

    ``greedy=False`` (what an evaluation with sampled moves uses): the message symbol
    and the MLP abstractor's keep decisions are sampled, as in training, so the policy
    evaluated is the one that was trained. ``greedy=True`` (with the most likely moves):
    the most likely symbol, and the edges whose keep score is positive. Training mode
    always samples. Every evaluator calls this with its own ``greedy``.
    """
    modules = [policies] if isinstance(policies, nn.Module) else list(policies)
    for module in modules:
        for part in module.modules():
            if hasattr(part, "greedy") and isinstance(part.greedy, bool):
                part.greedy = greedy


def make_policies(config: PolicyConfig) -> nn.ModuleList:
    """One independently initialised ``AgentPolicy`` per agent, or with
    ``share_parameters`` the same one at every index (``parameters()`` lists it once)."""
    if config.share_parameters:
        return nn.ModuleList([AgentPolicy(config)] * config.n_agents)
    return nn.ModuleList(AgentPolicy(config) for _ in range(config.n_agents))


def sample_moves(logits: Tensor, generator: Noise = None) -> Tensor:
    """int64 (B,) moves drawn from softmax(logits) with ``generator`` (a ``RowNoise``:
    each row from its own stream)."""
    return categorical(torch.softmax(logits.detach(), -1), generator)


def relay(sent_bits: Sequence[Tensor], received: Tensor) -> list[Tensor]:
    """Each receiver's input built from the senders' differentiable bits.

    Args:
        sent_bits: per agent, (B, bits) straight-through bits it sent on the last step.
        received: (N, B, N-1, bits) 0/1 what each receiver actually got (from the env),
            senders in increasing order without the receiver (``mjnav.world.channel.others``).

    Returns:
        Per receiver, (B, (N-1)·bits) equal to ``received`` in the forward pass; where
        the channel flipped or dropped a bit, the bit is ``1 - sent`` so the gradient
        still reaches the sender (with its sign turned, as the bit was).
    """
    n = len(sent_bits)
    out = []
    for i in range(n):
        senders = torch.stack([sent_bits[j] for j in range(n) if j != i], dim=1)
        flipped = (received[i] != senders.detach().round()).to(senders.dtype)
        bits = senders + flipped * (1.0 - 2.0 * senders)
        out.append(bits.flatten(1))
    return out
