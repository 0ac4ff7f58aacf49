"""The interface every rce-bench domain implements, and the domain registry.

A domain is a controlled system with image observations. The harness uses the vectorised
numpy methods below (data generation, planning on the real system); `make_env` returns the same
system as a real dm_env (dm_control `control.Environment`) for use outside the harness.
States are float64 numpy arrays [n, state_dim]; actions [n, action_dim]; images float32 in [0, 1].
"""
from __future__ import annotations

import abc
from typing import Any, Callable

import numpy as np

from bench.registry import Registry

DOMAINS: Registry[type["Domain"]] = Registry("env")

# (A [n, ds, ds], B [n, ds, du], c [n, ds]) such that s' ~= A s + B u + c near (s, u)
Linearization = tuple[Any, Any, Any]


class Domain(abc.ABC):
    """A domain built from its config section (`cfg.env`) and the run's noise level."""

    name: str
    state_dim: int
    action_dim: int
    n_frames: int          # 1, or 2 for domains that stack (previous, current) frames
    image_size: int        # square images: image_size x image_size pixels

    def __init__(self, params: dict, noise: float):
        self.params = dict(params)
        self.noise = float(noise)

    # --- shapes and bounds -------------------------------------------------------------
    @property
    def obs_shape(self) -> tuple[int, int, int]:
        return (self.n_frames, self.image_size, self.image_size)

    @property
    @abc.abstractmethod
    def action_low(self) -> np.ndarray: ...   # [du]

    @property
    @abc.abstractmethod
    def action_high(self) -> np.ndarray: ...  # [du]

    @property
    @abc.abstractmethod
    def noise_unit(self) -> np.ndarray: ...   # [ds], std of the process noise per unit level

    # --- dynamics, sampling, rendering (vectorised over the first axis) ----------------
    @abc.abstractmethod
    def sample_states(self, rng: np.random.Generator, n: int) -> np.ndarray: ...

    def sample_actions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.action_low, self.action_high, size=(n, self.action_dim))

    @abc.abstractmethod
    def step(self, s: np.ndarray, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """True one-control-step dynamics with process noise N(0, (noise*unit)^2)."""

    @abc.abstractmethod
    def render(self, s: np.ndarray) -> np.ndarray:
        """Images of the states: [n, H, W] float32 in [0, 1]."""

    def observe(self, s_prev: np.ndarray | None, s: np.ndarray) -> np.ndarray:
        """Observation x for state s: [n, n_frames, H, W] (frames oldest first)."""
        frames = [self.render(s)]
        if self.n_frames == 2:
            if s_prev is None:
                raise ValueError(f"{self.name} stacks two frames: observe() needs s_prev")
            frames.insert(0, self.render(s_prev))
        return np.stack(frames, axis=1)

    # --- the planning task ----------------------------------------------------------------
    @abc.abstractmethod
    def start_goal(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n (start, goal) state pairs of the task."""

    @abc.abstractmethod
    def goal_error(self, s: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """[n] distance of each state from its goal, in units of the goal region's size: the
        region is goal_error <= 1 (planar: the distance over the 2 px radius)."""

    def in_goal(self, s: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Boolean [n]: is each state inside its goal region (goal_error <= 1)."""
        return self.goal_error(s, goal) <= 1.0

    @property
    @abc.abstractmethod
    def cost_Q(self) -> np.ndarray: ...  # [ds, ds], planning loss on the true state (Eq. 9)

    @property
    @abc.abstractmethod
    def cost_R(self) -> np.ndarray: ...  # [du, du]

    @abc.abstractmethod
    def true_linearize(self, s: np.ndarray, u: np.ndarray) -> Linearization:
        """Local linear model of the noise-free true dynamics at (s, u), for the oracle."""

    def regression_features(self, s: np.ndarray) -> np.ndarray:
        """What `latent_r2` regresses the latent means on: [n, k] features of states s [n, ds].

        The state itself by default; domains with angles give (cos, sin) instead, since an
        image is a continuous function of those and not of an angle wrapped at +-pi.
        """
        return np.asarray(s)

    def true_step(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Noise-free true dynamics (the oracle's model)."""
        return self.step(s, u, rng=None)

    def make_env(self, seed: int | None = None):
        """This domain as a dm_env.Environment (dm_control control.Environment)."""
        raise NotImplementedError(f"{self.name} has no dm_env wrapper yet")


def build_domain(name: str, params: dict, noise: float) -> Domain:
    return DOMAINS.get(name)(params, noise)


def success_from_trajectory(in_goal: np.ndarray) -> np.ndarray:
    """Success per episode from in_goal [T+1, n]: reached the goal and stayed to the end.

    The episode succeeds when there is a step t* <= T from which every state up to T is inside
    the goal region (the paper: "reaches the goal within T and remains near it").
    """
    # in the goal at the end, and no exit after the first entry
    inside = in_goal.astype(bool)
    entered = np.cumsum(inside, axis=0) > 0            # [T+1, n] reached at or before t
    left_after_entry = (entered & ~inside).any(axis=0)  # [n]
    return inside[-1] & ~left_after_entry
