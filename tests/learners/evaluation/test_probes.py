"""Channel interventions at test time, and the channel and abstraction probes."""

import itertools

import numpy as np
import pytest
import torch

from learners.evaluation.batch import ChannelIntervention, StepRecord, evaluate_batch
from learners.evaluation.probes import AbstractionProbe, ChannelProbe, goal_direction
from learners.evaluation.stats import derangement
from learners.networks.policy import PolicyOutput, make_policies, set_greedy
from learners.training.config import TrainSpec
from mjnav.envs.batch import BatchObs
from mjnav.world.config import NavConfig
from mjnav.world.tiles import Tile

CONFIG = NavConfig(size=7, density=0.15, max_steps=20, comm_bits=3)


def policies(abstractor="none", config=CONFIG, seed=0):
    torch.manual_seed(seed)
    spec = TrainSpec.build(
        config,
        {
            "abstractor": abstractor,
            "encoder_layers": 1,
            "hidden": 8,
            "core": "none",
            "share_parameters": True,
        },
    )
    return make_policies(spec.policy).eval(), spec


def recorded(models, channel, rng=None, episodes=6):
    steps = []
    evaluate_batch(
        models,
        CONFIG,
        episodes,
        seed=3,
        generator=torch.Generator().manual_seed(0),
        channel=channel,
        rng=rng,
        recorder=steps.append,
    )
    return steps


def test_a_step_record_names_each_copys_episode_by_its_maze_seed():
    models, _ = policies()
    steps = []
    evaluate_batch(
        models,
        CONFIG,
        6,
        seed=3,
        generator=torch.Generator().manual_seed(0),
        batch=4,
        recorder=steps.append,
    )
    assert steps[0].episodes.tolist() == [3, 4, 5, 6] and steps[0].live.tolist() == [0, 1, 2, 3]
    # Every episode is recorded from its first step to its last, one step a record, in
    # one copy; episodes 7 and 8 start in the first copies to be done.
    seen: dict[int, list[tuple[int, int]]] = {}
    for s in steps:
        assert len(set(s.episodes.tolist())) == len(s.episodes)
        for copy, episode, step in zip(s.live, s.episodes, s.steps, strict=True):
            seen.setdefault(int(episode), []).append((int(copy), int(step)))
    assert sorted(seen) == list(range(3, 9))
    for records in seen.values():
        assert [step for _, step in records] == list(range(len(records)))
        assert len({copy for copy, _ in records}) == 1


def test_zeroed_messages_reach_the_policy_as_zeros_and_change_what_it_does():
    models, _ = policies()
    intact = recorded(models, "intact")
    zero = recorded(models, "zero")
    assert any(s.obs.messages[s.steps > 0].any() for s in intact)  # messages do flow
    assert all(not s.obs.messages.any() for s in zero)
    # The policy reads its messages: its move logits change once they are gone (the
    # sampled moves may not, as both runs draw from the same generator).
    assert torch.equal(intact[0].outputs[0].move_logits, zero[0].outputs[0].move_logits)
    assert not torch.equal(intact[1].outputs[0].move_logits, zero[1].outputs[0].move_logits)


def _obs(copies, start=0):
    """Observations whose received messages differ in every copy (copy k's bits: k)."""
    messages = np.stack([np.full((2, 1, 3), start + k, np.uint8) for k in range(copies)])
    return BatchObs(np.zeros((copies, 2, 3, 3), np.int8), messages, None)


def test_shuffle_never_gives_a_copy_its_own_messages():
    shuffle = ChannelIntervention("shuffle", np.random.default_rng(0))
    for trial in range(20):
        obs = _obs(5)
        out = shuffle(obs, np.arange(5), np.full(5, 1 + trial))
        assert sorted(map(bytes, out.messages)) == sorted(map(bytes, obs.messages))
        assert all(not np.array_equal(out.messages[k], obs.messages[k]) for k in range(5))
        assert np.array_equal(out.tiles, obs.tiles)
    two = shuffle(_obs(2), np.arange(2), np.array([3, 3]))  # two copies swap
    assert np.array_equal(two.messages[0], _obs(2).messages[1])
    same = _obs(2)
    assert ChannelIntervention("intact")(same, np.arange(2), np.ones(2, int)) is same
    with pytest.raises(ValueError, match="needs a numpy Generator"):
        ChannelIntervention("shuffle")
    with pytest.raises(ValueError, match="channel='loud' is invalid"):
        ChannelIntervention("loud")
    models, _ = policies()
    with pytest.raises(ValueError, match="channel='loud' is invalid"):
        evaluate_batch(models, CONFIG, 2, channel="loud")


def test_a_copy_playing_alone_reads_another_episodes_messages():
    shuffle = ChannelIntervention("shuffle", np.random.default_rng(0))
    # Nothing kept yet: the all-zero bits of an episode's first step.
    assert not shuffle(_obs(1, start=9), np.array([7]), np.array([4])).messages.any()
    # Episodes 0-2 at steps 1 and 2 earlier in the evaluation (their bits 10-12, then 20-22).
    shuffle(_obs(3, start=10), np.arange(3), np.full(3, 1))
    shuffle(_obs(3, start=20), np.arange(3), np.full(3, 2))

    def lone(episode, step):
        return shuffle(_obs(1, start=99), np.array([episode]), np.array([step])).messages[
            0, 0, 0, 0
        ]

    # Alone at step 2: another episode's messages of step 2, never its own.
    assert {int(lone(1, 2)) for _ in range(30)} == {20, 22}
    # Alone at a step no other episode reached: another episode's, at any step (what
    # the lone episodes above received, 9 and 99, kept too).
    assert {int(lone(0, 9)) for _ in range(300)} == {9, 11, 12, 21, 22, 99}
    # What a lone copy received is kept for the episodes after it, at its step.
    fresh = ChannelIntervention("shuffle", np.random.default_rng(1))
    fresh(_obs(1, start=42), np.array([0]), np.array([5]))
    assert fresh(_obs(1, start=7), np.array([1]), np.array([5])).messages[0, 0, 0, 0] == 42
    # At step 0 every episode reads the env's all-zero start; nothing is drawn.
    assert lone(0, 0) == 99
    with pytest.raises(ValueError, match="at least 2 rows"):
        derangement(1, np.random.default_rng(0))


def test_a_shuffle_of_one_episode_at_a_time_is_not_a_zeroing():
    # With batch=1 every episode plays alone; from the second on it reads earlier ones'.
    models, _ = policies()
    steps = []
    evaluate_batch(
        models,
        CONFIG,
        4,
        seed=3,
        generator=torch.Generator().manual_seed(0),
        batch=1,
        channel="shuffle",
        rng=np.random.default_rng(0),
        recorder=steps.append,
    )
    assert any(s.obs.messages[s.steps > 0].any() for s in steps)


def test_interventions_are_reproducible_and_intact_is_the_default():
    models, _ = policies()

    def run(**kw):
        return evaluate_batch(
            models, CONFIG, 8, seed=3, generator=torch.Generator().manual_seed(0), **kw
        )

    assert run() == run(channel="intact")
    assert run(channel="shuffle", rng=np.random.default_rng(1)) == run(
        channel="shuffle", rng=np.random.default_rng(1)
    )


def _record(symbols, tiles, positions, goals, moves, received, steps, arrived=None, episodes=None):
    """One StepRecord; by default every copy is an episode of its own (a fresh label)."""
    outputs = [
        PolicyOutput(
            torch.zeros(len(steps), 4),
            torch.zeros(len(steps)),
            None,
            torch.tensor(0.0),
            message_symbol=torch.as_tensor(s),
        )
        for s in symbols
    ]
    obs = BatchObs(tiles, received, None)
    n = len(steps)
    arrived = np.zeros((n, 2), bool) if arrived is None else arrived
    if episodes is None:
        episodes = np.arange(n) + next(_LABELS) * n
    return StepRecord(np.arange(n), obs, outputs, moves, positions, goals, arrived, steps, episodes)


_LABELS = itertools.count()


def test_channel_probe_measures_a_symbol_that_names_the_goal_in_view():
    rng = np.random.default_rng(0)
    probe = ChannelProbe(NavConfig(size=7, comm_bits=1))
    for _ in range(50):
        n = 40
        tiles = np.zeros((n, 2, 7, 7), np.int8)
        seen = rng.random((n, 2)) < 0.3
        tiles[:, :, 0, 0] = np.where(seen, Tile.GOAL, Tile.FLOOR)
        symbols = [seen[:, 0].astype(np.int64), rng.integers(0, 2, n)]  # agent 1 babbles
        moves = rng.integers(0, 4, (n, 2))
        # The receiver's move copies the message it got (bit 0 of its one sender).
        received = rng.integers(0, 2, (n, 2, 1, 1)).astype(np.uint8)
        moves[:, 1] = received[:, 1, 0, 0]
        probe(
            _record(
                symbols,
                tiles,
                rng.integers(0, 7, (n, 2, 2)),
                rng.integers(0, 7, (n, 2)),
                moves,
                received,
                np.ones(n, np.int64),
            )
        )
    summary = probe.summary(np.random.default_rng(1), null_draws=5)
    # Pooled over both senders, P(symbol 1 | goal seen) = 0.75 and P(1 | not seen) = 0.25,
    # P(1) = 0.4: I = H(0.4) − H(0.25) = 0.971 − 0.811 = 0.160 bits.
    assert summary["mi_symbol_goal_in_view"]["bits"] == pytest.approx(0.160, abs=0.02)
    assert summary["mi_symbol_goal_in_view"]["null_mean"] < 0.01
    # Receiver 1 moves by its message, receiver 0 at random over 4 moves: pooled,
    # I = H(M) − H(M | R) = 1.811 − 1.549 = 0.262 bits.
    assert summary["mi_received_next_move"]["bits"] == pytest.approx(0.262, abs=0.03)
    assert summary["symbols_used"] == 2


def test_goal_direction_codes_the_compass():
    positions = np.array([[3, 3], [3, 3], [1, 5], [5, 1], [3, 3]])
    goals = np.array([[3, 3], [0, 3], [3, 3], [3, 3], [6, 6]])
    assert goal_direction(positions, goals).tolist() == [4, 1, 6, 2, 8]


def test_abstraction_probe_counts_what_a_forced_abstractor_drops():
    models, spec = policies("mlp")
    scorer = models[0].perception.abstractor.out
    with torch.no_grad():
        scorer.weight.zero_()
        scorer.bias.fill_(-50.0)  # every keep score negative: greedy keeps no scored edge
    set_greedy(models, True)
    with AbstractionProbe(list(models), CONFIG, spec.policy.relations) as probe:
        evaluate_batch(models, CONFIG, 4, seed=3, greedy=True, recorder=probe)
    summary = probe.summary()
    views = summary["observations"]
    assert views > 0 and summary["nodes_removed_histogram"][48] == views  # all but its own
    assert summary["nodes_kept_fraction"]["self"] == 1.0
    assert summary["nodes_kept_fraction"]["floor"] == 0.0
    assert summary["edges_kept_overall"] == 0.0
    # Only the own node's forced agent edges could remain: floor keeps none of its edges.
    assert summary["edges_kept_by_class"]["floor"] == 0.0
    assert summary["example"] is None or summary["example"]["removed"] == 48
    with torch.no_grad():
        scorer.bias.fill_(50.0)  # keep everything
    with AbstractionProbe(list(models), CONFIG, spec.policy.relations) as probe:
        evaluate_batch(models, CONFIG, 4, seed=3, greedy=True, recorder=probe)
    summary = probe.summary()
    assert summary["edges_kept_overall"] == 1.0 and summary["nodes_removed_mean"] == 0.0
    assert summary["relation_set"] == spec.policy.relations  # the set's name, for the report
    assert set(summary["edges_kept_fraction"].values()) == {1.0}
    assert {v for v in summary["edges_kept_by_class"].values() if v is not None} == {1.0}
    # The hooks are gone after the block: nothing more is counted.
    evaluate_batch(models, CONFIG, 2, seed=3, greedy=True)
    assert probe.summary()["observations"] == summary["observations"]


def test_probes_refuse_what_the_policy_lacks():
    with pytest.raises(ValueError, match="comm_bits is 0"):
        ChannelProbe(NavConfig(size=7))
    torch.manual_seed(0)
    flat = make_policies(TrainSpec.build(CONFIG, {"encoder": "flat", "abstractor": "none"}).policy)
    with pytest.raises(ValueError, match="no graph abstractor"):
        AbstractionProbe(list(flat), CONFIG, "all14")


def test_channel_probe_measures_a_robot_on_the_goal_naming_its_cell():
    rng = np.random.default_rng(0)
    probe = ChannelProbe(NavConfig(size=7, comm_bits=2))
    cells = np.array([[1, 1], [1, 5], [5, 1], [5, 5]])
    for _ in range(50):
        n = 40
        k = rng.integers(0, 4, n)  # which of four cells holds the goal
        arrived = np.stack([rng.random(n) < 0.5, np.zeros(n, bool)], axis=1)
        # Robot 0 on the goal names the goal's cell; elsewhere both babble.
        symbols = [np.where(arrived[:, 0], k, rng.integers(0, 4, n)), rng.integers(0, 4, n)]
        received = rng.integers(0, 2, (n, 2, 1, 2)).astype(np.uint8)
        heard = received[:, 1, 0, 0].astype(np.int64) * 2 + received[:, 1, 0, 1]
        moves = rng.integers(0, 4, (n, 2))
        moves[:, 1] = np.where(arrived[:, 0], heard, moves[:, 1])  # robot 1 obeys the waiting one
        probe(
            _record(
                symbols,
                np.zeros((n, 2, 7, 7), np.int8),
                rng.integers(0, 7, (n, 2, 2)),
                cells[k],
                moves,
                received,
                np.ones(n, np.int64),
                arrived,
            )
        )
    summary = probe.summary(np.random.default_rng(1), null_draws=5)
    assert summary["samples_waiting_sent"] == pytest.approx(1000, rel=0.1)
    assert summary["samples_from_waiting"] == pytest.approx(1000, rel=0.1)
    # The symbol is the cell (4 equally likely): I = H(cell) = 2 bits; so is the move.
    assert summary["mi_waiting_symbol_goal_cell"]["bits"] == pytest.approx(2.0, abs=0.02)
    assert summary["mi_waiting_symbol_goal_cell"]["null_mean"] < 0.02
    assert summary["mi_from_waiting_next_move"]["bits"] == pytest.approx(2.0, abs=0.02)
    # Pooled with the receivers whose sender is not on the goal, it is far less.
    assert summary["mi_received_next_move"]["bits"] < 1.0


def test_channel_probe_without_a_sender_on_the_goal_reports_none():
    rng = np.random.default_rng(0)
    probe = ChannelProbe(NavConfig(size=7, comm_bits=1))
    n = 30
    received = rng.integers(0, 2, (n, 2, 1, 1)).astype(np.uint8)
    probe(
        _record(
            [rng.integers(0, 2, n)] * 2,
            np.zeros((n, 2, 7, 7), np.int8),
            rng.integers(0, 7, (n, 2, 2)),
            rng.integers(0, 7, (n, 2)),
            rng.integers(0, 4, (n, 2)),
            received,
            np.ones(n, np.int64),
        )
    )
    summary = probe.summary(np.random.default_rng(1), null_draws=2)
    assert summary["samples_waiting_sent"] == 0 and summary["samples_from_waiting"] == 0
    assert set(summary["mi_waiting_symbol_goal_cell"].values()) == {None}
    assert set(summary["mi_waiting_symbol_goal_cell"]) == {
        "bits",
        "null_mean",
        "null_max",
        "block_null_mean",
        "block_null_max",
    }
    assert summary["mi_symbol_goal_in_view"]["bits"] is not None


def test_the_block_null_sees_what_an_episodes_shared_samples_fake():
    # Robot 0 waits on the goal for the whole episode and sends one symbol, chosen at
    # random, never from the cell: nothing to find. With 60 episodes of 20 steps over
    # 16 cells and 16 symbols the estimate reads well above 0, and only the null that
    # keeps each episode's samples together reads as much.
    rng = np.random.default_rng(0)
    probe = ChannelProbe(NavConfig(size=7, comm_bits=4))
    cells = np.array([[r, c] for r in range(1, 5) for c in range(1, 5)])
    for episode in range(60):
        n = 20
        symbol, cell = rng.integers(0, 16), cells[rng.integers(0, 16)]
        arrived = np.stack([np.ones(n, bool), np.zeros(n, bool)], axis=1)
        received = rng.integers(0, 2, (n, 2, 1, 4)).astype(np.uint8)
        probe(
            _record(
                [np.full(n, symbol), rng.integers(0, 16, n)],
                np.zeros((n, 2, 7, 7), np.int8),
                rng.integers(0, 7, (n, 2, 2)),
                np.tile(cell, (n, 1)),
                rng.integers(0, 4, (n, 2)),
                received,
                np.arange(n) + 1,
                arrived,
                np.full(n, episode),
            )
        )
    waiting = probe.summary(np.random.default_rng(1), null_draws=10)["mi_waiting_symbol_goal_cell"]
    assert waiting["bits"] > 0.5
    assert waiting["null_max"] < 0.25 * waiting["bits"]
    assert waiting["block_null_mean"] == pytest.approx(waiting["bits"], rel=0.3)
