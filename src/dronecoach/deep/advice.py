"""Algorithm 1's two doors as Gymnasium wrappers, for any agent (ours, a library's, a script).

- `PolicyShaping(env, trainer, rate, channel)`: with probability `rate` (and the trainer's
  availability) the trainer's action replaces the one the agent is about to execute.
- `RewardShaping(env, trainer, rate, channel)`: with probability `rate` the trainer's evaluation
  of the step just taken (very bad / bad / well / perfect, the shaping rewards) replaces the
  environment's reward.
- `Shaping(env, trainer, channel, policy_shaping=, reward_shaping=)`: both at once, one draw row
  per step (the paper's fourth condition). The two single ones are this with the other rate 0.

Each step draws the `core.draws` row of N_DRAWS uniforms from the wrapper's own generator
(`seed`), used or not, in the layout the tabular learner uses, and calls the trainer's own
`advise_action` / `advise_evaluation`: with the same trainer and the same draws the advice
decisions are the tabular learner's (tests/test_deep_advice.py). The row of the coming step is
`wrapper.row` (an Algorithm-1 agent on top reads its exploration slots from it).

Rates are constants or `AdviceRate` schedules (read at the wrapper's episode count and its step
count across episodes, as the learner reads them); availability and accuracy are the
trainer's; the channel is any `AdviceChannel` (direct, voice table, a live person).

`info` gains `advice`: {"policy": (intended, delivered) or None, "reward": (intended,
delivered) or None} (delivered None: nothing arrived), `action` (what was executed), and
`env_reward` (the environment's reward before any replacement). An agent that learns off-policy
should store `info["action"]`, the executed action, as the paper's learner updates Q with it.
In continuous action mode the trainer's command is executed as its unit set-point
(`envs.uav_flight.discrete_command`) and a judge that needs a discrete action gets the nearest
command.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dronecoach.channels import AdviceChannel, DirectChannel
from dronecoach.core import draws
from dronecoach.core.actions import OUTCOME_NAMES
from dronecoach.core.rewards import ShapingRewards
from dronecoach.deep.trainers import as_flight_trainer
from dronecoach.learning.schedule import AdviceRate

OUTCOME_BY_NAME = {name: i for i, name in enumerate(OUTCOME_NAMES)}


class Shaping(gym.Wrapper):
    """Policy and reward shaping by a trainer through a channel; see the module docstring."""

    def __init__(
        self,
        env: gym.Env,
        trainer,
        channel: AdviceChannel | None = None,
        policy_shaping: float | AdviceRate = 0.0,
        reward_shaping: float | AdviceRate = 0.0,
        shaping: ShapingRewards | None = None,
        seed: int | np.random.SeedSequence = 0,
    ):
        super().__init__(env)
        for name, rate in (("policy_shaping", policy_shaping), ("reward_shaping", reward_shaping)):
            if not isinstance(rate, AdviceRate) and not 0.0 <= float(rate) <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {rate!r}")
        self.trainer = as_flight_trainer(trainer)
        self.channel = channel or DirectChannel()
        self.policy_shaping, self.reward_shaping = policy_shaping, reward_shaping
        self.shaping_values = (shaping or ShapingRewards()).by_class()
        self.rng = np.random.default_rng(seed)
        self.continuous = isinstance(env.action_space, gym.spaces.Box)
        self.episode, self.t, self.total_steps = -1, 0, 0
        self._row: np.ndarray | None = None
        self._obs: Any = None
        self._info: dict = {}

    @property
    def row(self) -> np.ndarray:
        """The draw row of the coming step (drawn once, when first needed)."""
        if self._row is None:
            self._row = draws.step_draws(self.rng)
        return self._row

    def rate(self, schedule: float | AdviceRate) -> float:
        if not isinstance(schedule, AdviceRate):
            return float(schedule)
        return schedule.at(max(self.episode, 0), self.total_steps)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.episode += 1
        self.t = 0
        self._obs, self._info = obs, info
        return obs, info

    def step(self, action):
        row = self.row
        self._row = None
        trainer, channel = self.trainer, self.channel
        s = trainer.state(self._obs, self._info)
        executed, policy = action, None
        rate = self.rate(self.policy_shaping)
        if rate > 0.0:
            advice = trainer.advise_action(s, row, rate, channel)
            if advice is not None:
                policy = (advice.intended, advice.delivered)
                if advice.delivered is not None:
                    executed = self._as_action(advice.delivered)
        obs, r, terminated, truncated, info = self.env.step(executed)
        reward, evaluation = r, None
        rate = self.rate(self.reward_shaping)
        if rate > 0.0:
            outcome = OUTCOME_BY_NAME[info["outcome"]]
            advice = trainer.advise_evaluation(
                s, self._as_command(executed), outcome, row, rate, channel
            )
            if advice is not None:
                evaluation = (advice.intended, advice.delivered)
                if advice.delivered is not None:
                    reward = float(self.shaping_values[advice.delivered])
        info = dict(info)
        info["advice"] = {"policy": policy, "reward": evaluation}
        info["action"] = executed
        info["env_reward"] = r
        self.t += 1
        self.total_steps += 1
        self._obs, self._info = obs, info
        return obs, reward, terminated, truncated, info

    def _as_action(self, command: int):
        """A trainer's command as this env's action."""
        if self.continuous:
            from dronecoach.envs.uav_flight import discrete_command

            return discrete_command(command).astype(np.float32)
        return int(command)

    def _as_command(self, action) -> int:
        """An executed action as a command index (the nearest one for a continuous action)."""
        if self.continuous:
            from dronecoach.envs.uav_flight import nearest_command

            return nearest_command(action)
        return int(action)


class PolicyShaping(Shaping):
    """The trainer's action replaces the agent's with probability `rate`."""

    def __init__(self, env, trainer, rate, channel=None, **kwargs):
        super().__init__(env, trainer, channel, policy_shaping=rate, **kwargs)


class RewardShaping(Shaping):
    """The trainer's evaluation replaces the step's reward with probability `rate`."""

    def __init__(self, env, trainer, rate, channel=None, **kwargs):
        super().__init__(env, trainer, channel, reward_shaping=rate, **kwargs)
