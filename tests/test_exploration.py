"""Local ε-greedy: the window, wrapping, truncation, uniformity, and the coin."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from gymnasium import spaces
from scipy.stats import chisquare

from sb3_pwcq.exploration import EpsilonGreedy
from sb3_pwcq.grid import ActionCodec

NVEC = [6, 24, 9]  # the robot's speed × direction × rotation


def explorer(
    delta, circular=(False, True, False), nvec=NVEC, actuators: str = "all"
) -> tuple[EpsilonGreedy, ActionCodec]:
    codec = ActionCodec(spaces.MultiDiscrete(nvec))
    return EpsilonGreedy(codec.actuator_table, codec.nvec, delta, list(circular), actuators), codec


def draws(delta, greedy_actuators, n=30_000, **kwargs) -> np.ndarray:
    explore, codec = explorer(delta, **kwargs)
    greedy = int(codec.to_index(np.array([greedy_actuators]))[0])
    rng = np.random.default_rng(0)
    indices = [explore.explore(greedy, rng) for _ in range(n)]
    return codec.actuator_table[indices]


def assert_uniform(values: np.ndarray, support: list[int]) -> None:
    counts = Counter(values.tolist())
    assert set(counts) == set(support)
    assert chisquare([counts[v] for v in support]).pvalue > 0.001


def test_window_truncates_ordinary_and_wraps_circular() -> None:
    sample = draws([1, 2, 1], (0, 23, 4))
    assert_uniform(sample[:, 0], [0, 1])  # speed 0 − 1 is out of range: window truncated to {0, 1}
    assert_uniform(sample[:, 1], [21, 22, 23, 0, 1])  # direction wraps around 24
    assert_uniform(sample[:, 2], [3, 4, 5])


def test_window_at_the_upper_end() -> None:
    sample = draws(2, (5, 0, 8))
    assert_uniform(sample[:, 0], [3, 4, 5])
    assert_uniform(sample[:, 1], [22, 23, 0, 1, 2])
    assert_uniform(sample[:, 2], [6, 7, 8])


def test_wide_window_is_uniform_over_all_values() -> None:
    sample = draws([3, 12, 4], (0, 0, 0))  # 2δ + 1 ≥ n on every actuator
    for actuator, n in enumerate(NVEC):
        assert_uniform(sample[:, actuator], list(range(n)))


def test_ordinary_epsilon_greedy_is_uniform_over_all_actions() -> None:
    sample = draws(None, (2, 5, 4), n=60_000)
    flat = np.ravel_multi_index(sample.T, NVEC)
    assert_uniform(flat, list(range(int(np.prod(NVEC)))))


def test_discrete_action_window() -> None:
    codec = ActionCodec(spaces.Discrete(10))
    explore = EpsilonGreedy(codec.actuator_table, codec.nvec, 2, False)
    rng = np.random.default_rng(1)
    assert_uniform(np.array([explore.explore(9, rng) for _ in range(6000)]), [7, 8, 9])


def test_coin_probability() -> None:
    explore, _ = explorer(1)
    rng = np.random.default_rng(2)
    greedy = 100
    chosen = np.array([explore.choose(greedy, 0.3, rng) for _ in range(20_000)])
    # an explorative draw may land on the greedy action itself (1 in 2·3·3 here), so P(≠ greedy) = .3 · 17/18
    assert abs((chosen != greedy).mean() - 0.3 * 17 / 18) < 0.01
    assert all(explore.choose(greedy, 0.0, rng) == greedy for _ in range(100))


@pytest.mark.parametrize("delta", [-1, [1, 1], 1.5, [1, -2, 0]])
def test_bad_delta(delta) -> None:
    with pytest.raises(ValueError, match="exploration_delta"):
        explorer(delta)


def test_one_actuator_moves_one_index_of_its_window_the_others_stay_greedy() -> None:
    greedy = np.array([2, 5, 4])
    sample = draws([1, 1, 1], tuple(greedy), actuators="one")
    changed = sample != greedy
    assert (changed.sum(axis=1) == 1).all(), "exactly one actuator changes"
    assert (np.abs(sample - greedy).sum(axis=1) == 1).all(), "by one index (δ = 1)"
    assert chisquare(changed.sum(axis=0)).pvalue > 0.001  # the actuator is uniform over the three
    # one speed step up alone: 1/3 (speed chosen) × 1/2 (up, not down), against 1/27 for the paper's draw
    speed_up = (sample == [3, 5, 4]).all(axis=1).mean()
    assert abs(speed_up - 1 / 6) < 0.01
    paper = draws([1, 1, 1], tuple(greedy))
    assert abs((paper == [3, 5, 4]).all(axis=1).mean() - 1 / 27) < 0.005


def test_one_actuator_respects_edges_wrapping_and_zero_windows() -> None:
    sample = draws([1, 2, 0], (0, 23, 4), actuators="one")
    assert (sample[:, 2] == 4).all(), "δ = 0: rotation never moves"
    speed_moved, heading_moved = sample[:, 0] != 0, sample[:, 1] != 23
    assert (speed_moved ^ heading_moved).all()
    assert set(sample[speed_moved, 0].tolist()) == {1}  # speed 0 can only go up
    assert_uniform(sample[heading_moved, 1], [21, 22, 0, 1])  # wraps, never stays at 23


def test_one_actuator_never_picks_an_actuator_with_a_single_value() -> None:
    # an actuator with one value cannot move: "one" always moves the other (it would retry forever otherwise)
    sample = draws([1, 1], (0, 2), n=2000, nvec=[1, 5], circular=(False, False), actuators="one")
    assert (sample[:, 0] == 0).all()
    assert_uniform(sample[:, 1], [1, 3])
    still = draws([0, 1], (1, 0), n=50, nvec=[3, 1], circular=(False, False), actuators="one")
    assert (still == [1, 0]).all()  # nothing can move (δ = 0, one value): the greedy action itself


def test_one_actuator_moves_a_two_valued_actuator_as_often_as_the_others() -> None:
    # an actuator with two values can move (to its other value): "one" picks it as often as the other one
    sample = draws([1, 1], (0, 2), n=2000, nvec=[2, 5], circular=(False, False), actuators="one")
    moved = sample[:, 0] != 0
    assert set(sample[moved, 0].tolist()) == {1} and (sample[moved, 1] == 2).all()
    assert 0.45 < moved.mean() < 0.55


def test_unknown_actuators_mode_is_refused() -> None:
    codec = ActionCodec(spaces.MultiDiscrete(NVEC))
    with pytest.raises(ValueError, match="exploration_actuators='some'"):
        EpsilonGreedy(codec.actuator_table, codec.nvec, 1, False, "some")


def test_most_visited_tie_break_takes_the_most_updated_of_the_maximal_actions() -> None:
    from sb3_pwcq import PWCQLB
    from tests.toy_envs import Chain

    first = PWCQLB(Chain(), q_init=-100.0)
    visited = PWCQLB(Chain(), q_init=-100.0, policy_kwargs=dict(tie_break="most_visited"))
    for model in (first, visited):
        model.policy.visits[0] = [2, 7]  # both actions at −100: a tie; action 1 was updated more often
        model.policy.visits[1] = [5, 1]
    assert first.predict(0, deterministic=True)[0] == 0
    assert visited.predict(0, deterministic=True)[0] == 1
    assert visited.predict(1, deterministic=True)[0] == 0
    visited.q_table = np.array([[-100.0, -100.5], [-100.0, -100.0], [-100.0, -100.0]])
    assert visited.predict(0, deterministic=True)[0] == 0  # no tie: the maximum wins whatever the visits
    near = np.array([[-100.0, -100.4], [-100.0, -100.0], [-100.0, -100.0]])
    visited.q_table = near
    assert visited.predict(0, deterministic=True)[0] == 0  # −100.4 is not tied with −100 ...
    tolerant = PWCQLB(Chain(), q_init=-100.0, policy_kwargs=dict(tie_break="most_visited", tie_tolerance=0.5))
    tolerant.q_table = near
    tolerant.policy.visits[0] = [2, 7]
    assert tolerant.predict(0, deterministic=True)[0] == 1  # ... but it is within a tolerance of 0.5
    with pytest.raises(ValueError, match="tie_break='random'"):
        PWCQLB(Chain(), policy_kwargs=dict(tie_break="random"))
    with pytest.raises(ValueError, match=r"tie_tolerance=-1\.0 must be ≥ 0"):
        PWCQLB(Chain(), policy_kwargs=dict(tie_break="most_visited", tie_tolerance=-1.0))


def test_uninformed_cells_take_the_demonstrated_action_in_predict_only(tmp_path) -> None:
    """uninformed_action="demonstrated": where a cell's best value is still the start, predict takes the
    demonstrator's most frequent action there; learning's greedy draw and informed cells are unchanged."""
    from sb3_pwcq import PWCQLB
    from sb3_pwcq.demonstrations import Demonstrations
    from tests.toy_envs import Chain

    env = Chain()
    # the demonstrator: action 1 twice and 0 once in cell 0, action 0 in cell 1; never in cell 2
    recording = Demonstrations(
        env.observation_space,
        env.action_space,
        observations=np.array([0, 1, 0, 1, 0]),
        actions=np.array([1, 0, 1, 0, 0]),
        rewards=[-1.0, 10.0, -1.0, 10.0, -1.0],
        next_observations=np.array([1, 2, 1, 2, 1]),
        terminated=[False, True, False, True, False],
        truncated=[False, False, False, False, True],
    )
    kwargs = dict(q_init=-100.0, learning_rate=0.5, demo_epochs=1)
    paper = PWCQLB(env, **kwargs)
    fallback = PWCQLB(env, **kwargs, policy_kwargs=dict(uninformed_action="demonstrated"))
    for model in (paper, fallback):
        model.pretrain(recording, n_epochs=3)  # the counts are per call, not per pass
    assert fallback.policy.demo_action_counts.tolist() == [[1, 2], [2, 0], [0, 0]]
    assert fallback.policy.demonstrated == [1, 0, -1]
    table = np.full((3, 2), -100.0)
    table[1] = [-99.0, -100.0]  # cell 1 holds evidence: its maximum decides
    for model in (paper, fallback):
        model.q_table = table
    assert paper.predict(0, deterministic=True)[0] == 0  # the paper: the first of the tied maxima
    assert fallback.predict(0, deterministic=True)[0] == 1  # no evidence: the demonstrator's modal action
    assert fallback.predict(1, deterministic=True)[0] == 0
    assert fallback.predict(2, deterministic=True)[0] == 0  # never demonstrated: the tie break
    table[0] = [-100.0, -100.0 + 1e-6]  # above the start by more than the margin: evidence, greedy again
    fallback.q_table = table
    assert fallback.predict(0, deterministic=True)[0] == 1 and fallback.policy.row_greedy[0] == 1
    table[0] = [-100.0 + 1e-6, -100.0]
    fallback.q_table = table
    assert fallback.predict(0, deterministic=True)[0] == 0
    wide = PWCQLB(env, **kwargs, policy_kwargs=dict(uninformed_action="demonstrated", uninformed_margin=1e-3))
    wide.pretrain(recording)
    wide.q_table = table
    assert wide.predict(0, deterministic=True)[0] == 1  # within 1e-3 of the start: still no evidence
    # learning's greedy choice does not consult the demonstrations: uniform among the tied maxima
    fallback.q_table = np.full((3, 2), -100.0)
    rng = np.random.default_rng(0)
    assert Counter(fallback.policy.sample_greedy(0, rng) for _ in range(400)).keys() == {0, 1}
    # saved and loaded with the model (no pickle needed for the counts: a torch buffer)
    fallback.save(tmp_path / "model.zip")
    loaded = PWCQLB.load(tmp_path / "model.zip")
    assert loaded.policy.uninformed_action == "demonstrated" and loaded.policy.demonstrated == [1, 0, -1]
    assert loaded.predict(0, deterministic=True)[0] == 1
    with pytest.raises(ValueError, match="uninformed_action='teacher'"):
        PWCQLB(env, policy_kwargs=dict(uninformed_action="teacher"))
    with pytest.raises(ValueError, match=r"uninformed_margin=-1\.0 must be ≥ 0"):
        PWCQLB(env, policy_kwargs=dict(uninformed_margin=-1.0))


def test_greedy_pessimism_discounts_rarely_updated_actions_in_predict_only() -> None:
    """greedy_pessimism=c: predict maximises Q − c / √(n + 1); c = 0 is the plain maximum."""
    from sb3_pwcq import PWCQLB
    from tests.toy_envs import Chain

    model = PWCQLB(Chain(), q_init=-100.0, policy_kwargs=dict(greedy_pessimism=0.3))
    model.q_table = np.array([[-99.9, -99.95], [-99.0, -99.5], [-100.0, -100.0]])
    model.policy.visits[0] = [0, 8]  # −99.9 − 0.3 = −100.2 against −99.95 − 0.1 = −100.05: the tried one
    model.policy.visits[1] = [0, 8]  # −99.3 against −99.6: a lead larger than the penalty keeps the maximum
    assert model.predict(0, deterministic=True)[0] == 1
    assert model.predict(1, deterministic=True)[0] == 0
    model.policy.visits[0] = [8, 8]  # equally tried: −99.9 − 0.1 against −99.95 − 0.1, the maximum
    assert model.predict(0, deterministic=True)[0] == 0
    rng = np.random.default_rng(0)
    assert model.policy.sample_greedy(0, rng) == 0  # learning's greedy choice is the plain maximum
    plain = PWCQLB(Chain(), q_init=-100.0)
    plain.q_table = model.q_table
    plain.policy.visits[0] = [0, 8]
    assert plain.predict(0, deterministic=True)[0] == 0
    with pytest.raises(ValueError, match=r"greedy_pessimism=-0\.1 must be ≥ 0"):
        PWCQLB(Chain(), policy_kwargs=dict(greedy_pessimism=-0.1))


def test_uninformed_min_updates_also_distrusts_a_rarely_updated_greedy_action() -> None:
    from sb3_pwcq import PWCQLB
    from tests.toy_envs import Chain

    kwargs = dict(uninformed_action="demonstrated", uninformed_min_updates=3)
    model = PWCQLB(Chain(), q_init=-100.0, policy_kwargs=kwargs)
    model.policy.count_demonstrated(np.array([0, 0, 1]), np.array([1, 1, 0]))
    model.q_table = np.array([[-99.5, -100.0], [-100.0, -99.5], [-100.0, -100.0]])
    model.policy.visits[0] = [2, 9]  # the greedy action 0 rests on 2 updates: the demonstrated 1 instead
    model.policy.visits[1] = [9, 3]  # the greedy action 1 rests on 3: kept, though the demonstrator took 0
    assert model.predict(0, deterministic=True)[0] == 1
    assert model.predict(1, deterministic=True)[0] == 1
    model.policy.visits[0] = [3, 9]
    assert model.predict(0, deterministic=True)[0] == 0
    assert model.predict(2, deterministic=True)[0] == 0  # never demonstrated: the greedy choice
    with pytest.raises(ValueError, match=r"uninformed_min_updates=-1 must be an integer ≥ 0"):
        PWCQLB(Chain(), policy_kwargs=dict(uninformed_min_updates=-1))
