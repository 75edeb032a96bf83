"""Double DQN (van Hasselt et al. 2016) on UAVFlight-v0's discrete commands, CleanRL style.

Read top to bottom: the hyper-parameters (`Config`), the Q-network, the replay buffer, the
training loop, greedy evaluation. PyTorch on the CPU (the optional extra `dronecoach[deep]`;
why PyTorch: docs/deep.md). Double DQN: the online network picks the next action, the target
network (copied every `target_network_frequency` steps) values it; Huber loss; linear
epsilon decay over `exploration_steps`; n-step returns (`n_step`: the reward of the exit
reaches the start of a 60-step flight in fewer updates).

The agent sees the environment's rewards times `reward_scale` (the env keeps the paper's
values: +1000 at the exit, -20 a collision, about +-1.5 a step of progress); with 0.01 the
exit is worth 10 and a step of progress 0.015 inside the Huber loss.

Advice: train it on an env wrapped in `deep.advice.Shaping` (or PolicyShaping /
RewardShaping) and it stores the *executed* action (`info["action"]`) and the reward it got,
as the paper's learner updates Q. Everything random comes from `seed` (exploration, replay
sampling: NumPy; initial weights: torch), so a run repeats on one machine with one thread
count.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class Config:
    """Hyper-parameters (CleanRL's dqn.py names where they exist)."""

    total_steps: int = 100_000  # env steps of training
    learning_rate: float = 5e-4
    end_learning_rate: float | None = None  # linear decay to this over total_steps (None: none)
    max_grad_norm: float | None = None  # gradient norm clipped to this (None: not clipped)
    buffer_size: int = 100_000
    gamma: float = 0.99
    n_step: int = 3  # rewards summed over so many steps before bootstrapping
    target_network_frequency: int = 500  # env steps between target updates ...
    tau: float = 1.0  # ... which move the target this far to the online net (1: a hard copy)
    batch_size: int = 128
    start_e: float = 1.0
    end_e: float = 0.05
    exploration_fraction: float = 0.3  # of total_steps to decay epsilon over ...
    exploration_steps: int | None = None  # ... or over so many env steps (wins if given)
    learning_starts: int = 1_000
    train_frequency: int = 4  # env steps per gradient step
    hidden: int = 128
    reward_scale: float = 0.01  # the paper's rewards (+1000 at the exit) times this ...
    step_cost: float = 0.0  # ... minus this per step (after scaling): hovering is not free
    threads: int = 1  # torch intra-op threads
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.total_steps, self.batch_size, self.train_frequency, self.n_step) < 1:
            raise ValueError("total_steps, batch_size, train_frequency and n_step must be >= 1")
        if not 0.0 <= self.end_e <= self.start_e <= 1.0:
            raise ValueError("need 0 <= end_e <= start_e <= 1")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError("need 0 < tau <= 1")


class QNetwork(nn.Module):
    def __init__(self, n_obs: int, n_actions: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(n_obs, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, n_actions),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Replay:
    """A ring buffer of n-step transitions: observation, action, the discounted reward sum
    R, the observation n steps later, and the discount of its value (gamma^n, 0 past the
    episode's end). The target is R + discount * Q_target(next, argmax Q(next))."""

    def __init__(self, size: int, n_obs: int):
        self.obs = np.zeros((size, n_obs), np.float32)
        self.next_obs = np.zeros((size, n_obs), np.float32)
        self.actions = np.zeros(size, np.int64)
        self.rewards = np.zeros(size, np.float32)
        self.discounts = np.zeros(size, np.float32)
        self.size, self.n, self.i = size, 0, 0

    def add(self, o, a, r, o2, discount) -> None:
        i = self.i
        self.obs[i], self.actions[i], self.rewards[i], self.next_obs[i] = o, a, r, o2
        self.discounts[i] = discount
        self.i = (i + 1) % self.size
        self.n = min(self.n + 1, self.size)

    def sample(self, rng: np.random.Generator, k: int):
        j = rng.integers(0, self.n, size=k)
        return (
            torch.from_numpy(self.obs[j]),
            torch.from_numpy(self.actions[j]),
            torch.from_numpy(self.rewards[j]),
            torch.from_numpy(self.next_obs[j]),
            torch.from_numpy(self.discounts[j]),
        )


class NStep:
    """The last n steps of the episode; `push` gives the n-step transitions now complete."""

    def __init__(self, n: int, gamma: float):
        self.n, self.gamma, self.steps = n, gamma, []

    def push(self, o, a, r, o2, terminated: bool, ended: bool) -> list[tuple]:
        self.steps.append((o, a, r))
        out = []
        while self.steps and (len(self.steps) == self.n or ended):
            ret = sum(r_ * self.gamma**k for k, (_o, _a, r_) in enumerate(self.steps))
            discount = 0.0 if terminated else self.gamma ** len(self.steps)
            o0, a0, _ = self.steps.pop(0)
            out.append((o0, a0, ret, o2, discount))
        return out


def epsilon(cfg: Config, step: int) -> float:
    span = cfg.exploration_steps or cfg.exploration_fraction * cfg.total_steps
    span = max(1.0, span)
    return max(cfg.end_e, cfg.start_e + (cfg.end_e - cfg.start_e) * step / span)


@dataclass
class Result:
    """A trained agent and its learning curves."""

    q: nn.Module  # the Q-network (DQN) or the actor (SAC)
    config: object
    episodes: list[dict]  # per episode: env_steps (at its end), return, received, reached, ...
    evaluations: list[dict]  # per evaluation: env_steps, success rate, mean steps
    env_steps: int
    wall_s: float
    best_at: int | None = None  # env steps of the evaluation whose network `q` is (keep_best)
    test: dict | None = None  # `q` evaluated on the held-out test seeds (test_episodes > 0)


def new_episode() -> dict:
    """An episode's running totals (advice: pieces intended; misheard: delivered as another;
    rejected: nothing arrived, as the tabular episodes.csv counts them)."""
    return {"return": 0.0, "received": 0.0, "steps": 0, "collisions": 0, "advice": 0,
            "misheard": 0, "rejected": 0}  # fmt: skip


def count_advice(ep: dict, info: dict) -> None:
    """Add a step's advice (`info["advice"]` of deep.advice.Shaping) to the episode's totals."""
    for pair in info.get("advice", {}).values():
        if pair is not None:
            ep["advice"] += 1
            ep["rejected"] += pair[1] is None
            ep["misheard"] += pair[1] is not None and pair[1] != pair[0]


TEST_SEED = 50_000  # final test episodes' first seed: never trained on, never used to select


def greedy_policy(q: QNetwork) -> Callable[[np.ndarray], int]:
    def act(obs) -> int:
        with torch.inference_mode():
            return int(q(torch.as_tensor(obs, dtype=torch.float32)[None]).argmax())

    return act


class Agent:
    """One Double-DQN agent's learning state: the networks, the optimiser, the replay and the
    n-step queue, with its own generator (exploration, replay sampling). `train` drives it
    over an env; a live teaching session (`deep.teach`) drives it one step at a time."""

    def __init__(self, n_obs: int, n_actions: int, cfg: Config):
        torch.set_num_threads(cfg.threads)
        torch.manual_seed(cfg.seed)
        self.cfg, self.n_actions = cfg, n_actions
        self.rng = np.random.default_rng(cfg.seed)
        self.q = QNetwork(n_obs, n_actions, cfg.hidden)
        self.target = QNetwork(n_obs, n_actions, cfg.hidden)
        self.target.load_state_dict(self.q.state_dict())
        self.opt = torch.optim.Adam(self.q.parameters(), lr=cfg.learning_rate, foreach=True)
        self.buf = Replay(min(cfg.buffer_size, cfg.total_steps), n_obs)
        self.recent = NStep(cfg.n_step, cfg.gamma)
        self.greedy = greedy_policy(self.q)
        self.steps = 0  # env steps observed

    def act(self, obs) -> int:
        """Epsilon-greedy at the current step (an advice wrapper may replace the action)."""
        if self.rng.random() < epsilon(self.cfg, self.steps):
            return int(self.rng.integers(self.n_actions))
        return self.greedy(obs)

    def observe(self, obs, a: int, r: float, obs2, terminated: bool, ended: bool) -> None:
        """Store the step (a: the executed action, r: the reward received), then learn: one
        Double-DQN update every train_frequency steps, the target copied every
        target_network_frequency steps."""
        cfg, step = self.cfg, self.steps
        scaled = r * cfg.reward_scale - cfg.step_cost
        for t in self.recent.push(obs, a, scaled, obs2, terminated, ended):
            self.buf.add(*t)
        if step >= cfg.learning_starts and step % cfg.train_frequency == 0:
            self.update()
        if step % cfg.target_network_frequency == 0:
            if cfg.tau >= 1.0:
                self.target.load_state_dict(self.q.state_dict())
            else:  # Polyak averaging
                with torch.no_grad():
                    for t, q in zip(self.target.parameters(), self.q.parameters(), strict=True):
                        t.lerp_(q, cfg.tau)
        self.steps += 1

    def update(self) -> None:
        o, a, r, o2, discount = self.buf.sample(self.rng, self.cfg.batch_size)
        both = self.q(torch.cat((o, o2)))  # one forward pass for both (fewer torch calls)
        pred = both[: len(o)].gather(1, a[:, None]).squeeze(1)
        with torch.no_grad():
            best = both[len(o) :].argmax(1, keepdim=True)
            y = r + discount * self.target(o2).gather(1, best).squeeze(1)
        loss = nn.functional.smooth_l1_loss(pred, y)
        self.opt.zero_grad()
        loss.backward()
        cfg = self.cfg
        if cfg.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.q.parameters(), cfg.max_grad_norm, foreach=True)
        if cfg.end_learning_rate is not None:
            frac = min(1.0, self.steps / cfg.total_steps)
            lr = cfg.learning_rate + frac * (cfg.end_learning_rate - cfg.learning_rate)
            for group in self.opt.param_groups:
                group["lr"] = lr
        self.opt.step()

    def q_values(self, obs) -> np.ndarray:
        with torch.inference_mode():
            return self.q(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()


def train(
    env: gym.Env,
    cfg: Config,
    eval_env: gym.Env | None = None,
    eval_every: int = 0,
    eval_episodes: int = 10,
    progress: Callable[[int, dict], None] | None = None,
    deadline_s: float | None = None,
    keep_best: bool = False,
    test_episodes: int = 0,
) -> Result:
    """Train on `env` for cfg.total_steps env steps (or until `deadline_s` of wall time).

    Every `eval_every` steps the greedy policy flies `eval_episodes` episodes of `eval_env`
    from seeds 10000, 10001, ... (the learning curve). With `keep_best` the returned network
    is the one of the best such evaluation (the latest among equals), not the last: the
    greedy policy of a DQN swings from one evaluation to the next. With `test_episodes` the
    returned network then flies that many episodes from TEST_SEED on (seeds neither trained
    on nor used to choose it): `Result.test`, the honest final figure."""
    agent = Agent(env.observation_space.shape[0], env.action_space.n, cfg)
    episodes, evaluations = [], []
    best, best_at = None, None
    start = time.perf_counter()
    obs, info = env.reset(seed=cfg.seed)
    ep = new_episode()
    for step in range(cfg.total_steps):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        # What was executed and received (an advice wrapper may have replaced both).
        agent.observe(obs, int(info.get("action", a)), r, obs2, term, term or trunc)
        ep["return"] += info.get("env_reward", r)
        ep["received"] += r
        ep["steps"] += 1
        ep["collisions"] += info.get("outcome") == "collision"
        count_advice(ep, info)
        obs = obs2
        if term or trunc:
            ep.update(
                episode=len(episodes), env_steps=step + 1, reached=info.get("outcome") == "target"
            )
            episodes.append(ep)
            if progress is not None:
                progress(step + 1, ep)
            ep = new_episode()
            obs, info = env.reset()
        if eval_env is not None and eval_every and (step + 1) % eval_every == 0:
            ev = evaluate(eval_env, agent.greedy, eval_episodes)
            ev["env_steps"] = step + 1
            ev["wall_s"] = time.perf_counter() - start
            evaluations.append(ev)
            if keep_best and (best is None or ev["success"] >= best[0]):
                best = (ev["success"], copy.deepcopy(agent.q.state_dict()))
                best_at = step + 1
            if progress is not None:
                progress(step + 1, ev)
        if deadline_s is not None and time.perf_counter() - start > deadline_s:
            break
    if best is not None:
        agent.q.load_state_dict(best[1])
    wall = time.perf_counter() - start
    test = None
    if test_episodes and eval_env is not None:
        test = evaluate(eval_env, agent.greedy, test_episodes, seed=TEST_SEED)
    return Result(agent.q, cfg, episodes, evaluations, step + 1, wall, best_at, test)


def evaluate(env: gym.Env, policy: Callable, episodes: int, seed: int = 10_000) -> dict:
    """Greedy episodes from seeds seed, seed + 1, ...: success rate and mean steps."""
    reached, steps = 0, []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        n, done = 0, False
        while not done:
            obs, _r, term, trunc, info = env.step(policy(obs))
            n += 1
            done = term or trunc
        reached += info["outcome"] == "target"
        steps.append(n)
    return {"success": reached / episodes, "mean_steps": float(np.mean(steps))}


def throughput(env: gym.Env, cfg: Config, seconds: float) -> tuple[int, float]:
    """(env steps, wall s) of training for about `seconds` (updates included)."""
    big = Config(**{**asdict(cfg), "total_steps": 10_000_000})
    res = train(env, big, deadline_s=seconds)
    return res.env_steps, res.wall_s
