"""The bootstrap and mutual-information estimates behind the paper's verdicts."""

import numpy as np
import pytest

from learners.evaluation.stats import (
    block_permutation_null,
    bootstrap_difference,
    bootstrap_mean,
    bootstrap_seed_difference,
    entropy,
    mutual_information,
    permutation_null,
)


def seeds(rng, means, episodes=400, sd=0.5):
    return [rng.normal(m, sd, episodes) for m in means]


def test_bootstrap_difference_finds_a_real_difference_and_not_a_false_one():
    rng = np.random.default_rng(0)
    a, b = seeds(rng, [1.0, 1.05, 0.95]), seeds(rng, [0.7, 0.75, 0.65])
    d = bootstrap_difference(a, b, np.random.default_rng(1))
    assert d.low > 0.15 and d.high < 0.45 and d.excludes_zero
    assert d.estimate == pytest.approx(
        np.mean([x.mean() for x in a]) - np.mean([x.mean() for x in b])
    )
    same = bootstrap_difference(a, seeds(rng, [1.0, 1.05, 0.95]), np.random.default_rng(2))
    assert same.low < 0 < same.high and not same.excludes_zero


def test_pairing_by_episode_removes_the_mazes_shared_variation():
    rng = np.random.default_rng(3)
    maze = rng.normal(0, 1.0, 500)  # the same hard and easy mazes for both variants
    a = [maze + 0.1 + rng.normal(0, 0.1, 500) for _ in range(3)]
    b = [maze + rng.normal(0, 0.1, 500) for _ in range(3)]
    paired = bootstrap_difference(a, b, np.random.default_rng(4))
    unpaired = bootstrap_difference(
        a, [x[rng.permutation(500)] for x in b], np.random.default_rng(4)
    )
    assert paired.excludes_zero and paired.low > 0.05
    assert (paired.high - paired.low) < 0.5 * (unpaired.high - unpaired.low)


def test_the_seed_level_is_resampled():
    rng = np.random.default_rng(5)
    # Seeds disagree strongly: the interval must be wide even with many episodes.
    a, b = (
        seeds(rng, [1.5, 0.5, 1.0], episodes=2000, sd=0.1),
        seeds(rng, [1.0, 1.0, 1.0], 2000, 0.1),
    )
    d = bootstrap_difference(a, b, np.random.default_rng(6))
    assert d.low < 0 < d.high
    m = bootstrap_mean(a, np.random.default_rng(7))
    assert m.low < 0.8 and m.high > 1.2 and m.estimate == pytest.approx(1.0, abs=0.01)


def test_bootstrap_errors_name_the_problem():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="no seeds"):
        bootstrap_mean([], rng)
    with pytest.raises(ValueError, match="seed 1 has no per-episode values"):
        bootstrap_mean([[1.0], []], rng)
    with pytest.raises(ValueError, match="10 vs 12 episodes"):
        bootstrap_difference([np.ones(10)], [np.ones(12)], rng)
    # Unpaired seed counts are the caller's to pair, not truncated here.
    with pytest.raises(ValueError, match="as many seeds on both sides: 2 vs 3"):
        bootstrap_difference([np.ones(5)] * 2, [np.ones(5)] * 3, rng)
    with pytest.raises(ValueError, match="as many seeds on both sides: 3 vs 2"):
        bootstrap_seed_difference([1.0, 2.0, 3.0], [1.0, 2.0], rng)


def test_seed_difference():
    d = bootstrap_seed_difference([2.0, 2.1, 1.9], [1.0, 1.1, 0.9], np.random.default_rng(0))
    assert d.estimate == pytest.approx(1.0) and d.low > 0.8 and d.high < 1.2
    mixed = bootstrap_seed_difference([2.0, 0.0, 1.0], [1.0, 1.0, 1.0], np.random.default_rng(0))
    assert mixed.low < 0 < mixed.high


def test_mutual_information_of_known_distributions():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 4, 50_000)
    assert mutual_information(x, x) == pytest.approx(2.0, abs=0.01)  # H of 4 uniform symbols
    assert mutual_information(x, rng.integers(0, 4, 50_000)) < 0.001
    # A noisy binary channel: flip 10% → 1 − H(0.1) = 0.531 bits.
    bit = rng.integers(0, 2, 100_000)
    noisy = np.where(rng.random(100_000) < 0.1, 1 - bit, bit)
    assert mutual_information(bit, noisy) == pytest.approx(0.531, abs=0.01)
    assert entropy(x) == pytest.approx(2.0, abs=0.01)


def test_the_correction_and_the_null_handle_many_rare_symbols():
    rng = np.random.default_rng(1)
    x, y = rng.integers(0, 512, 4000), rng.integers(0, 4, 4000)  # independent
    corrected = mutual_information(x, y)
    null_mean, null_max = permutation_null(x, y, np.random.default_rng(2), draws=10)
    assert corrected < 0.2  # the plug-in alone reads ~0.27 bits here
    assert corrected <= null_max + 0.05 and null_mean < 0.2
    with pytest.raises(ValueError, match="3 x values vs 2 y values"):
        mutual_information([1, 2, 3], [1, 2])


def test_the_block_null_keeps_what_samples_of_one_episode_share():
    # X and Y fixed within each of 200 episodes of 50 samples and independent across
    # them: 10,000 samples, but only 200 independent pairs over 8 x 8 values. The
    # estimate reads far above 0; breaking the pairing one sample at a time hides why.
    rng = np.random.default_rng(0)
    episodes = np.repeat(np.arange(200), 50)
    x, y = rng.integers(0, 8, 200)[episodes], rng.integers(0, 8, 200)[episodes]
    bits = mutual_information(x, y)
    sample_mean, _ = permutation_null(x, y, np.random.default_rng(1), draws=10)
    block = block_permutation_null(x, y, episodes, np.random.default_rng(1), draws=10)
    assert block is not None
    block_mean, block_max = block
    assert bits > 0.1 and sample_mean < 0.02
    # Plug-in bias with 200 pairs: 7 · 7 / (2 · 200 · ln 2) = 0.177 bits, less the
    # Miller–Madow correction made for 10,000 samples (0.005); the null reads about that.
    assert block_mean == pytest.approx(0.172, abs=0.04) and bits <= block_max
    # A real dependence stands far above the block null: Y copies X in every episode.
    same = block_permutation_null(x, x, episodes, np.random.default_rng(1), draws=10)
    assert same is not None and mutual_information(x, x) > 2.5 > 5 * same[1]


def test_the_block_null_pairs_whole_episodes_in_order():
    # Two episodes, their samples interleaved as a probe appends them step by step.
    # Each draw can only set one's X beside the other's Y, in order, cycled or cut to its
    # length. Repeated X values make the MI depend on which Y sits beside which X.
    episodes = ["a", "b", "a", "b", "a"]  # a: samples 0, 2, 4; b: samples 1, 3
    x, y = [0, 1, 0, 1, 1], [3, 7, 4, 8, 5]  # a's Y 3, 4, 5; b's Y 7, 8
    result = block_permutation_null(x, y, episodes, np.random.default_rng(0), draws=3)
    assert result is not None
    # a's X 0, 0, 1 beside b's Y 7, 8, 7 (cycled); b's X 1, 1 beside a's Y 3, 4 (cut).
    expected = mutual_information([0, 0, 1, 1, 1], [7, 8, 7, 3, 4])
    assert result == pytest.approx((expected, expected))
    assert expected != pytest.approx(mutual_information([0, 0, 1, 1, 1], [7, 7, 8, 3, 4]))
    assert block_permutation_null(x, y, ["a"] * 5, np.random.default_rng(0)) is None
    with pytest.raises(ValueError, match="5 x values, 5 y values and 4 block labels"):
        block_permutation_null(x, y, episodes[:4], np.random.default_rng(0))


def test_the_block_null_matches_a_pairing_built_by_hand_on_interleaved_blocks():
    rng = np.random.default_rng(3)
    blocks = rng.integers(0, 7, 300)  # 7 episodes, interleaved
    x, y = rng.integers(0, 3, 300), rng.integers(0, 4, 300)
    cycle = np.random.default_rng(11).permutation(7)  # what derangement draws first
    got = block_permutation_null(x, y, blocks, np.random.default_rng(11), draws=1)
    assert got is not None
    partner = np.empty(7, np.int64)
    partner[cycle] = np.roll(cycle, 1)
    assert (partner != np.arange(7)).all()
    xs, ys = [], []
    for b in range(7):
        mine, theirs = np.flatnonzero(blocks == b), np.flatnonzero(blocks == partner[b])
        xs += list(x[mine])
        ys += [y[theirs[k % theirs.size]] for k in range(mine.size)]
    assert got[0] == pytest.approx(mutual_information(xs, ys))
