"""Every hyperparameter of a training run, in one config (TOML on disk, msgspec here).

Defaults are the paper's Table 2 where it gives a value (ε 0.6 × 0.9997 per step down
to 0.1, Adam, learning rate 1e-3 for DQN and 1e-4 for DRQN, L2 1e-2, γ 0.99, batch
64, 500,000 steps, LSTM window 5); the rest (replay size, train frequency, target
sync, LSTM width, loss) the paper leaves open, and each field says what was chosen.
Every Struct forbids unknown fields, so a misspelt key in a config file is an error
naming it, not a silently ignored setting.
"""

from __future__ import annotations

import math
from typing import Literal

import msgspec

from rlslam.domain.policy.map_crop import CropConfig
from rlslam.domain.policy.rollout_config import RolloutConfig
from rlslam.domain.rewards import RewardConfig

Algo = Literal["dqn", "ddqn", "drqn", "rollout"]
ALGOS: tuple[Algo, ...] = ("dqn", "ddqn", "drqn")
Loss = Literal["mse", "huber"]
LIDAR_BEAMS = 360
"""Beams per scan of the simulated LiDAR every training run scans with (the simulators'
robot, `rlslam.adapters.sim.RobotConfig().beams`). The domain may not import the
adapters, so the count is repeated here (a unit test pins the two equal) and `env.beams`
is checked against it when the config is read, not at the run's first reset."""


def _finite(owner: str, struct: msgspec.Struct) -> None:
    """ValueError naming the first NaN or ±inf float in `struct`, nested Structs and tuples
    included: TOML spells both, and NaN passes every `<` check, so one reached torch
    (`weight_decay = nan`); no field of a run's config has a use for either."""
    for name in struct.__struct_fields__:
        value, key = getattr(struct, name), f"{owner}.{name}" if owner else name
        if isinstance(value, msgspec.Struct):
            _finite(key, value)
        for item in value if isinstance(value, tuple) else (value,):
            if isinstance(item, float) and not math.isfinite(item):
                raise ValueError(f"{key} must be finite, got {item}")


def _positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not value > 0:
            raise ValueError(f"{owner}.{name} must be > 0, got {value}")


class LearnConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The Q-learner: network, optimiser, replay, ε-greedy exploration."""

    algo: Algo = "dqn"
    """dqn: 2 × FC → 4, targets from the online network (paper eq. 5); ddqn: the same
    with a target network and double-Q targets; drqn: LSTM → FC → 4 over the window,
    with a target network and double-Q targets."""
    steps: int = 500_000
    """Environment steps of the run (all environments together)."""
    learning_rate: float | None = None
    """Adam step size; None: 1e-3 for dqn/ddqn, 1e-4 for drqn (Table 2)."""
    weight_decay: float = 1e-2
    """L2 regularisation coefficient (Adam's weight_decay, Table 2)."""
    gamma: float = 0.99
    """Discount factor γ."""
    batch_size: int = 64
    """Transitions (dqn/ddqn) or windows (drqn) per update."""
    buffer_size: int = 50_000
    """Replay capacity [steps]; each step stores one state, windows are rebuilt from it."""
    learning_starts: int | None = None
    """Steps collected before the first update; None: batch_size (dqn/ddqn) or
    batch_size · window (drqn), as the paper's Fig. 3 describes."""
    train_every: int = 4
    """Environment steps per gradient update (the paper does not say; SB3's default)."""
    target_sync: int = 250
    """Updates between copies of the online network into the target network (ddqn, drqn)."""
    actor_sync: int = 1
    """Updates between copies of the learner's weights into the actors' frozen network."""
    overlap: bool = False
    """Run the updates in a learner process, on another core, while the actor steps the
    environments. The actor then acts on the weights one update older (a fixed lag:
    as deterministic as without, resumable bit for bit, but a different run)."""
    hidden: int = 512
    """Width of the fully connected layers (Table 2's networks: 512)."""
    lstm_hidden: int = 256
    """Width of the DRQN's LSTM (the paper does not say)."""
    window: int | None = None
    """States per observation (eq. 11); None: 1 for dqn/ddqn, 5 for drqn."""
    loss: Loss = "mse"
    """TD loss: mse (paper eq. 5) or huber (smooth L1, bounded gradients)."""
    max_grad_norm: float = 10.0
    """Gradients are clipped to this global norm."""
    epsilon_start: float = 0.6
    """ε at step 0 (Table 2)."""
    epsilon_decay: float = 0.9997
    """ε is multiplied by this per environment step (Table 2)."""
    epsilon_min: float = 0.1
    """ε never falls below this (Table 2)."""
    n_step: int = 1
    """Map family only: decisions of reward summed before the double-Q target
    bootstraps (n-step DDQN, `rlslam.domain.policy.map_learner`); 1: one-step
    targets; at least an episode's decisions: its Monte-Carlo return."""
    mc_mix: float = 0.0
    """Map family only: weight β of the episode's Monte-Carlo return G in the target,
    y = (1 − β) · y_n + β · G (mixed Monte-Carlo); 0: the n-step target alone."""

    def __post_init__(self) -> None:
        _positive("learn", steps=self.steps, batch_size=self.batch_size,
                  buffer_size=self.buffer_size, train_every=self.train_every,
                  target_sync=self.target_sync, actor_sync=self.actor_sync,
                  hidden=self.hidden, lstm_hidden=self.lstm_hidden,
                  max_grad_norm=self.max_grad_norm)  # fmt: skip
        if self.learning_rate is not None:
            _positive("learn", learning_rate=self.learning_rate)
        if self.window is not None and self.window < 1:
            raise ValueError(f"learn.window must be >= 1, got {self.window}")
        if not 0 <= self.gamma <= 1:
            raise ValueError(f"learn.gamma must be in [0, 1], got {self.gamma}")
        if not self.weight_decay >= 0:
            raise ValueError(f"learn.weight_decay must be >= 0, got {self.weight_decay}")
        if not 0 <= self.epsilon_min <= self.epsilon_start <= 1:
            raise ValueError("learn: need 0 <= epsilon_min <= epsilon_start <= 1")
        if not 0 < self.epsilon_decay <= 1:
            raise ValueError(f"learn.epsilon_decay must be in (0, 1], got {self.epsilon_decay}")
        _positive("learn", n_step=self.n_step)
        if not 0 <= self.mc_mix <= 1:
            raise ValueError(f"learn.mc_mix must be in [0, 1], got {self.mc_mix}")
        if self.buffer_size < 2 * self.effective_window + 2:
            raise ValueError("learn.buffer_size must hold at least two windows")

    @property
    def recurrent(self) -> bool:
        """Whether the network is the DRQN's LSTM."""
        return self.algo == "drqn"

    @property
    def double(self) -> bool:
        """Whether targets come from a target network with double-Q action choice."""
        return self.algo in ("ddqn", "drqn")

    @property
    def effective_window(self) -> int:
        """The window w actually used."""
        return self.window if self.window is not None else (5 if self.recurrent else 1)

    @property
    def effective_learning_rate(self) -> float:
        """The Adam step size actually used."""
        if self.learning_rate is not None:
            return self.learning_rate
        return 1e-4 if self.recurrent else 1e-3

    @property
    def effective_learning_starts(self) -> int:
        """Steps before the first update."""
        if self.learning_starts is not None:
            return self.learning_starts
        return self.batch_size * (self.effective_window if self.recurrent else 1)


class EnvConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The training worlds and how an episode runs in them."""

    worlds: tuple[str, ...] = ("env1",)
    """Shipped world names or world files; environment k trains on world k mod len."""
    generated: int = 0
    """Generated apartments added to the training worlds (0: none)."""
    generated_seed: int = 0
    """Seed of the generated apartments."""
    validation: int = 0
    """Generated apartments held back for the periodic greedy evaluation (seed
    generated_seed, indices after the training ones); 0: evaluate on the first world."""
    reward: Literal["sparse", "completeness", "information-gain"] = "completeness"
    """Reward (paper eqs. 6, 7, 9)."""
    slam: Literal["rbpf", "ground-truth"] = "ground-truth"
    """Mapping during training: ground-truth poses (fast) or the particle filter."""
    collision: Literal["no-reset", "reset"] = "no-reset"
    """Collision handling (paper §5.1.1)."""
    sim: Literal["raster", "pybullet"] = "raster"
    """Simulator."""
    beams: int | None = None
    """Beams in the state (a divisor of the LiDAR's `LIDAR_BEAMS`, 360); None: all."""
    particles: int = 50
    """RBPF particles (slam = rbpf)."""
    slam_threads: int = 1
    """Threads of the particle filter's per-particle kernels (slam = rbpf; at most
    numba's NUMBA_NUM_THREADS): the same results for any count, so a second core
    that the learner leaves idle can take half the filter's step (rlslam-train lets
    idle OpenMP threads sleep, OMP_WAIT_POLICY=PASSIVE, so they do not spin there)."""
    step_limit: int | None = None
    """Steps per episode; None: each world's own."""
    envs: int = 1
    """Environments stepped side by side (subprocesses when > 1)."""

    def __post_init__(self) -> None:
        if not self.worlds and not self.generated:
            raise ValueError("env: no training world (worlds is empty and generated = 0)")
        _positive("env", envs=self.envs, particles=self.particles, slam_threads=self.slam_threads)
        if self.generated < 0 or self.validation < 0:
            raise ValueError("env.generated and env.validation must be >= 0")
        if self.step_limit is not None:
            _positive("env", step_limit=self.step_limit)
        if self.beams is not None and (self.beams < 1 or LIDAR_BEAMS % self.beams):
            # the state min-pools whole groups of beams (`rlslam.domain.state.normalise_beams`)
            raise ValueError(
                f"env.beams = {self.beams}: must divide the LiDAR's {LIDAR_BEAMS} beams"
            )


class RunConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Seeding, evaluation and checkpoints of a run."""

    seed: int = 0
    """Seeds the network, the replay sampling, ε-greedy and every episode."""
    eval_every: int = 5_000
    """Environment steps between greedy evaluations (0: only at the end)."""
    eval_episodes: int = 1
    """Greedy episodes per evaluation (per validation world)."""
    checkpoint_every: int = 10_000
    """Environment steps between checkpoints (and one at the end)."""
    threads: int = 1
    """Torch threads of the learner (the machine's cores are shared with the envs)."""
    pin: bool = False
    """With `learn.overlap`: the learner process on the last core this process may run
    on, the actor (and the filter's threads) on the others, so neither migrates."""

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"run.seed must be >= 0, got {self.seed}")
        _positive("run", eval_episodes=self.eval_episodes,
                  checkpoint_every=self.checkpoint_every, threads=self.threads)  # fmt: skip
        if self.eval_every < 0:
            raise ValueError(f"run.eval_every must be >= 0, got {self.eval_every}")


class RewardSettings(RewardConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The reward values and scales (see `rlslam.domain.rewards.RewardConfig`)."""


class MapConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The map-aware family (`policy = "map"`): a learned choice among frontier candidates.

    Each decision is a macro action (the frontier planner drives to the chosen
    candidate); its reward is −(path driven until the next decision) [m] ·
    `reward_scale`, and the episode's last decision also pays `unfinished_penalty` [m]
    when the map was not completed and `collision_penalty` [m] per collision. The
    learner is DDQN over decisions (`[learn]`: gamma per decision, batch, lr, target
    sync, ε per environment step, buffer_size in decisions, train_every = updates
    per decision).
    """

    crop: CropConfig = CropConfig()
    """Crop sizes and K."""
    distance_scale: float = 3.0
    """The frontier planner's distance weight, which orders the K candidates [1/m]."""
    gain_scale: float = 1.0
    """The frontier planner's gain weight [1/m]."""
    width: int = 64
    """Width of the crop embeddings; the scorer's hidden layers are twice this."""
    cost_scale: float = 1.0
    """c in Q = scorer − c · Δcost / 10 (`map_chooser`): the weight of the frontier
    cost's prior; any c > 0 makes the untrained network choose the cheapest."""
    reward_scale: float = 0.1
    """Rewards are metres times this (Q-values near 1 in size)."""
    unfinished_penalty: float = 20.0
    """Charged [m] when an episode ends without completing the map."""
    collision_penalty: float = 1.0
    """Charged [m] per collision of the episode."""
    rollout: RolloutConfig = RolloutConfig()
    """`[learn] algo = "rollout"`: fork-labelled data and its supervised fit."""

    def __post_init__(self) -> None:
        _positive("map", width=self.width, reward_scale=self.reward_scale,
                  cost_scale=self.cost_scale)  # fmt: skip
        if min(self.distance_scale, self.gain_scale) < 0:
            raise ValueError("map.distance_scale and map.gain_scale must be >= 0")


class TrainConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """One training run: `[env]`, `[learn]`, `[run]`, `[reward]` and `[map]` of the TOML
    file, and which family (`policy`: "paper", the paper's vector state and 4 actions;
    "map", the map-aware candidate chooser)."""

    policy: Literal["paper", "map"] = "paper"
    env: EnvConfig = EnvConfig()
    learn: LearnConfig = LearnConfig()
    run: RunConfig = RunConfig()
    reward: RewardSettings = RewardSettings()
    map: MapConfig = MapConfig()

    def __post_init__(self) -> None:
        _finite("", self)  # here once, for every section and the Structs nested in them
        if self.learn.algo == "rollout" and self.policy != "map":
            raise ValueError('learn.algo = "rollout" needs policy = "map"')
        if self.learn.algo == "drqn" and self.policy == "map":
            raise ValueError(
                'learn.algo = "drqn": policy = "map" learns with "ddqn" (over decisions) '
                'or "rollout"'
            )
        if self.policy == "paper" and (self.learn.n_step != 1 or self.learn.mc_mix):
            raise ValueError('learn.n_step and learn.mc_mix apply to policy = "map" only')
