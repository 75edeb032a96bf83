"""Algorithm 1 one step at a time with a Double-DQN agent: what a person teaches live.

`learning.qlearning.Learner` is the paper's Algorithm 1 split into two halves per step
(`choose`/`take`, then `learn`), with the advisor's two doors in them; `teach.session`
paces it for a person. `DeepLearner` is that same Learner with a Double-DQN agent
(`deep.dqn.Agent`) in the Q-table's place: its own action is epsilon-greedy on the network
(the row's exploration slots, epsilon from the agent's schedule at its step count), and the
update stores the step (executed action, reward received) and trains the network. Advice,
draws, episode statistics and everything else are the Learner's, so `dronecoach teach
--agent dqn --backend flight` runs on the same session, server and page.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dronecoach.core import draws
from dronecoach.core.rewards import ShapingRewards
from dronecoach.deep import dqn
from dronecoach.learning.qlearning import Held, Learner, QLearningConfig

MODEL_FILE = "dqn.pt"  # the network a session saves (torch state dict)


class DeepLearner(Learner):
    """`Learner` with a `dqn.Agent` for the Q-table (see the module docstring)."""

    def __init__(
        self,
        env,
        config: dqn.Config,
        rng: np.random.Generator,
        advisor=None,
        channel=None,
        shaping: ShapingRewards | None = None,
    ):
        n_actions = env.action_space.n
        # The Learner's table is a placeholder: q_row / own_action / update_q use the agent.
        super().__init__(
            env, QLearningConfig(), rng, advisor, channel, shaping, q=np.zeros((1, n_actions))
        )
        self.agent = dqn.Agent(env.observation_space.shape[0], n_actions, config)

    def own_action(self, row: np.ndarray) -> int:
        agent = self.agent
        if row[draws.EXPLORE] < dqn.epsilon(agent.cfg, agent.steps):
            return draws.pick(row[draws.RANDOM_ACTION], agent.n_actions)
        return agent.greedy(self.s)

    def q_row(self) -> np.ndarray:
        return self.agent.q_values(self.s)

    def update_q(self, h: Held, r: float) -> None:
        self.agent.observe(h.s, h.a, r, h.s2, h.terminated, h.terminated or h.truncated)

    def save(self, folder: Path) -> Path:
        """The network's weights, in `folder`/dqn.pt (through a temporary file)."""
        import torch

        path = Path(folder) / MODEL_FILE
        tmp = path.with_name(f".{MODEL_FILE}.tmp")
        torch.save(self.agent.q.state_dict(), tmp)
        tmp.replace(path)
        return path


def live_config(seed: int = 0) -> dqn.Config:
    """Double DQN for a person's pace (a few steps per second, hundreds per session): learn
    from step 100, one update per step, epsilon 1 -> 0.05 over the first 1,000 steps."""
    return dqn.Config(
        total_steps=100_000,
        learning_starts=100,
        train_frequency=1,
        exploration_steps=1_000,
        batch_size=64,
        seed=seed,
    )
