"""The seed-level tests and mutual-information estimates behind the paper's verdicts."""

import numpy as np
import pytest

from learners.evaluation.stats import (
    block_permutation_null,
    entropy,
    holm,
    minimum_detectable_effect,
    mutual_information,
    permutation_null,
    power,
    seed_t_test,
    seeds_needed,
    spread_limits,
    t_half_width,
)


def simulated_differences(rng, seeds, trials, effect=0.0, between=0.03, episodes=1000, sd=0.3):
    """Per trial, per seed: a difference of two variants' episode means when the variants
    differ by ``effect`` and training seeds spread by ``between`` (3× the episode
    standard error of 0.3 / √1000 ≈ 0.0095 at the defaults)."""
    seed_effect = effect + rng.normal(0.0, between, size=(trials, seeds))
    noise = rng.normal(0.0, sd * np.sqrt(2.0 / episodes), size=(trials, seeds))
    return seed_effect + noise


@pytest.mark.parametrize("seeds", [3, 5])
def test_the_seed_interval_covers_a_true_null_with_between_seed_variance(seeds):
    rng = np.random.default_rng(seeds)
    trials = simulated_differences(rng, seeds, 1000)
    covered = [
        seed_t_test(row).interval.low <= 0.0 <= seed_t_test(row).interval.high for row in trials
    ]
    assert np.mean(covered) >= 0.93
    # The p-value agrees with the interval: a 95% interval excludes 0 exactly when p < 0.05.
    for row in trials[:200]:
        test = seed_t_test(row)
        assert test.interval.excludes_zero == (test.p < 0.05)


def test_the_seed_interval_is_students_t_over_the_per_seed_values():
    test = seed_t_test([0.022, 0.001, 0.022])
    # mean 0.015, s = 0.012124, t(0.975, 2) = 4.3027: half-width 0.030118
    assert test.estimate == pytest.approx(0.015)
    assert test.interval.low == pytest.approx(0.015 - 0.030118, abs=1e-5)
    assert test.interval.high == pytest.approx(0.015 + 0.030118, abs=1e-5)
    # t = 0.015 / (0.012124 / √3) = 2.1429; on 2 degrees of freedom the two-sided p is
    # 1 − t / √(2 + t²) = 0.1654.
    assert test.p == pytest.approx(0.1654, abs=1e-4)
    assert t_half_width([0.022, 0.001, 0.022]) == pytest.approx(0.030118, abs=1e-5)
    one = seed_t_test([0.3])
    assert one.interval is None and np.isnan(one.p) and np.isnan(t_half_width([0.3]))
    # Seeds that do not vary: no spread to test against, so no p-value.
    flat = seed_t_test([0.1, 0.1])
    assert np.isnan(flat.p) and flat.interval.low == flat.interval.high == pytest.approx(0.1)
    assert np.isnan(t_half_width([0.1, float("nan"), 0.2]))  # a seed without the value
    with pytest.raises(ValueError, match="no values"):
        seed_t_test([])
    with pytest.raises(ValueError, match="not all finite"):
        seed_t_test([0.1, float("nan")])


def test_holm_against_a_hand_worked_case():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 → the
    # running maximum 0.02, 0.03, 0.06, 0.06, back in the order given.
    adjusted = holm([0.01, 0.04, 0.03, 0.005])
    assert adjusted == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.6]) == pytest.approx([1.0, 1.0])  # capped at 1
    # A comparison without a test is left out of m.
    with_gap = holm([0.01, float("nan"), 0.04])
    assert with_gap[0] == pytest.approx(0.02) and np.isnan(with_gap[1])
    assert with_gap[2] == pytest.approx(0.04)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        holm([1.5])


def test_power_the_detectable_effect_and_the_seeds_needed_agree():
    # The MDE is the effect with 80% power; with many seeds it approaches the normal
    # approximation (z(0.975) + z(0.8)) · σ / √n, and with few it is larger (t's tails).
    mde = minimum_detectable_effect(1.0, 10)
    assert power(mde, 1.0, 10) == pytest.approx(0.8, abs=1e-6)
    normal = (1.959964 + 0.841621) / np.sqrt(10)
    assert mde > normal
    assert minimum_detectable_effect(1.0, 400) == pytest.approx(
        (1.959964 + 0.841621) / 20, rel=0.01
    )
    assert power(0.0, 1.0, 10) == pytest.approx(0.05, abs=1e-9)  # the level under the null
    # The seeds needed at that effect are the 10 that define it, fewer at a larger effect,
    # more at a stricter level.
    assert seeds_needed(mde + 1e-6, 1.0) == 10
    assert seeds_needed(2 * mde, 1.0) < 10 < seeds_needed(mde + 1e-6, 1.0, alpha=0.01)
    assert seeds_needed(0.0, 1.0) is None and seeds_needed(0.01, 1.0, most=50) is None
    assert np.isnan(minimum_detectable_effect(1.0, 1))
    # Simulated: at the MDE of 5 seeds the test rejects about 80% of the time.
    rng = np.random.default_rng(11)
    effect = minimum_detectable_effect(0.05, 5)
    rejected = [seed_t_test(row).p < 0.05 for row in rng.normal(effect, 0.05, size=(2000, 5))]
    assert np.mean(rejected) == pytest.approx(0.8, abs=0.03)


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


def test_the_spread_limits_are_chi_square_and_hold_80_percent():
    # 3 seeds, s = 1: χ²(0.9, 2) = −2 ln 0.1 = 4.6052 and χ²(0.1, 2) = −2 ln 0.9 = 0.2107,
    # so the 80% interval is sqrt(2 / 4.6052) = 0.6590 to sqrt(2 / 0.2107) = 3.0808.
    low, high = spread_limits(1.0, 3)
    assert low == pytest.approx(0.6590, abs=1e-4) and high == pytest.approx(3.0808, abs=1e-4)
    rng = np.random.default_rng(5)
    samples = rng.normal(0.0, 2.0, size=(4000, 3))
    limits = [spread_limits(float(np.std(row, ddof=1)), 3) for row in samples]
    assert np.mean([lo <= 2.0 <= hi for lo, hi in limits]) == pytest.approx(0.8, abs=0.025)
    assert all(np.isnan(v) for v in spread_limits(1.0, 1))
