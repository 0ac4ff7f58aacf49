"""Planning episodes and their metrics: Eq. 9 and the success rule."""
import numpy as np
import torch
from omegaconf import OmegaConf

from bench.domains import build_domain
from bench.domains.base import success_from_trajectory
from bench.episodes import planning_loss, run_episodes
from bench.policies import OracleMPCPolicy, RandomPolicy

PLAN = OmegaConf.create({"latent_q": 1.0, "latent_r": 0.01, "final_weight": 1.0, "jacobian": "model"})


def test_success_needs_reaching_and_staying():
    episodes = [[0, 0, 0, 1], [0, 1, 1, 1], [1, 0, 1, 1], [0, 0, 0, 0], [1, 1, 0, 1]]
    got = success_from_trajectory(np.array(episodes, bool).T)       # [T, B]
    assert got.tolist() == [True, True, False, False, False]


def test_planning_loss_is_eq9():
    d = build_domain("planar", {}, 0.0)
    states = np.array([[[0.0, 0.0]], [[1.0, 2.0]], [[3.0, 3.0]]])   # [T+1, B, 2]
    actions = np.array([[[1.0, 2.0]], [[2.0, 1.0]]])
    goal = np.array([[3.0, 3.0]])
    expected = 0.01 * ((4 + 1) + 0) + 0.01 * (5 + 5)
    assert np.allclose(planning_loss(d, states, actions, goal), expected)


def test_oracle_reaches_the_goal_and_random_does_not():
    d = build_domain("planar", {}, 0.0)
    rng = np.random.default_rng(0)
    start, goal = d.start_goal(rng, 4)
    torch.set_num_threads(1)
    oracle = OracleMPCPolicy(d, None, PLAN, 20, 3, torch.Generator().manual_seed(0), torch.device("cpu"))
    ep = run_episodes(d, oracle, start, goal, 40, rng)
    assert ep.success.all(), ep.states[-1] - goal
    assert ep.reached.all() and (ep.final_error <= 1.0).all()
    assert np.abs(ep.actions).max() <= 3.0
    rand = RandomPolicy(d, None, PLAN, 20, 3, torch.Generator().manual_seed(0), torch.device("cpu"))
    ep_r = run_episodes(d, rand, start, goal, 40, rng)
    assert not ep_r.success.any()
    assert ep_r.plan_loss.mean() > 2 * ep.plan_loss.mean()
    assert ep_r.final_error.mean() > 1.0


class _ThereAndBack:
    """Heads straight for the goal, then walks back towards the start (both on the free diagonal)."""

    def __init__(self, turn: int):
        self.turn, self.t = turn, 0

    def reset(self, obs, s, goal_obs, goal):
        self.start, self.goal, self.t = s.copy(), goal, 0

    def act(self, obs, s):
        self.t += 1
        target = self.goal if self.t <= self.turn else self.start
        return np.clip(target - s, -3.0, 3.0)


def test_reached_counts_an_episode_that_enters_the_goal_and_leaves_it():
    d = build_domain("planar", {}, 0.0)
    rng = np.random.default_rng(1)
    start = np.array([[4.0, 4.0], [5.0, 5.0], [3.5, 3.5]])
    goal = np.array([[36.0, 36.0], [35.0, 35.0], [37.0, 37.0]])
    ep = run_episodes(d, _ThereAndBack(turn=20), start, goal, 30, rng)   # 16 steps reach it
    assert ep.reached.all() and not ep.success.any()
    np.testing.assert_allclose(ep.final_error, np.linalg.norm(ep.states[-1] - goal, axis=1) / 2.0)
    assert (ep.final_error > 1.0).all()
