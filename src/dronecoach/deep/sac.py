"""Soft Actor-Critic (Haarnoja et al. 2018) on UAVFlight-v0's continuous commands, CleanRL style.

Read top to bottom: hyper-parameters (`Config`), the twin soft Q-networks, the squashed
Gaussian actor, the training loop with automatic entropy tuning, greedy (mean-action)
evaluation. PyTorch on the CPU (`dronecoach[deep]`). As `deep.dqn`, it stores the executed
action (`info["action"]`, a policy-shaping trainer's command as its unit set-point) and is
seeded throughout.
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

from dronecoach.deep.dqn import TEST_SEED, Result, count_advice, evaluate, new_episode


@dataclass(frozen=True)
class Config:
    """Hyper-parameters (CleanRL's sac_continuous_action.py names)."""

    total_steps: int = 100_000
    buffer_size: int = 100_000
    gamma: float = 0.99
    tau: float = 0.005
    batch_size: int = 256
    learning_starts: int = 2_000
    policy_lr: float = 3e-4
    q_lr: float = 1e-3
    policy_frequency: int = 2
    train_frequency: int = 2  # env steps per update (CleanRL: 1)
    hidden: int = 128
    alpha: float = 0.2  # initial entropy weight, tuned towards -dim(A)
    reward_scale: float = 0.01
    threads: int = 1
    seed: int = 0


def mlp(n_in: int, n_out: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
        nn.Linear(hidden, n_out),
    )  # fmt: skip


class Actor(nn.Module):
    LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0

    def __init__(self, n_obs: int, n_act: int, hidden: int):
        super().__init__()
        self.body = mlp(n_obs, 2 * n_act, hidden)
        self.n_act = n_act

    def forward(self, x):
        mean, log_std = self.body(x).split(self.n_act, dim=-1)
        log_std = torch.tanh(log_std)
        log_std = self.LOG_STD_MIN + 0.5 * (self.LOG_STD_MAX - self.LOG_STD_MIN) * (log_std + 1)
        return mean, log_std

    def sample(self, x):
        mean, log_std = self(x)
        normal = torch.distributions.Normal(mean, log_std.exp())
        u = normal.rsample()
        a = torch.tanh(u)  # actions in [-1, 1], the env's Box
        log_prob = (normal.log_prob(u) - torch.log(1 - a.pow(2) + 1e-6)).sum(-1)
        return a, log_prob, torch.tanh(mean)


def mean_action(actor: Actor) -> Callable[[np.ndarray], np.ndarray]:
    """The actor's greedy (mean, squashed) action of an observation."""

    def act(obs) -> np.ndarray:
        with torch.inference_mode():
            return actor.sample(torch.as_tensor(obs, dtype=torch.float32)[None])[2][0].numpy()

    return act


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
    """Train on `env`; `keep_best` and `test_episodes` as in `dqn.train` (the actor of the best
    greedy evaluation, then tested on the held-out seeds from TEST_SEED)."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    actor = Actor(n_obs, n_act, cfg.hidden)
    qs = [mlp(n_obs + n_act, 1, cfg.hidden) for _ in range(2)]
    targets = [mlp(n_obs + n_act, 1, cfg.hidden) for _ in range(2)]
    for q, t in zip(qs, targets, strict=True):
        t.load_state_dict(q.state_dict())
    q_opt = torch.optim.Adam([p for q in qs for p in q.parameters()], lr=cfg.q_lr)
    a_opt = torch.optim.Adam(actor.parameters(), lr=cfg.policy_lr)
    log_alpha = torch.tensor(np.log(cfg.alpha), dtype=torch.float32, requires_grad=True)
    alpha_opt = torch.optim.Adam([log_alpha], lr=cfg.q_lr)
    target_entropy = -float(n_act)
    size = min(cfg.buffer_size, cfg.total_steps)
    obs_b = np.zeros((size, n_obs), np.float32)
    next_b = np.zeros((size, n_obs), np.float32)
    act_b = np.zeros((size, n_act), np.float32)
    rew_b = np.zeros(size, np.float32)
    done_b = np.zeros(size, np.float32)
    n_stored = 0

    greedy = mean_action(actor)
    best, best_at = None, None

    episodes, evaluations = [], []
    start = time.perf_counter()
    obs, _info = env.reset(seed=cfg.seed)
    ep = new_episode()
    step = 0
    for step in range(cfg.total_steps):
        if step < cfg.learning_starts:
            a = rng.uniform(-1.0, 1.0, n_act).astype(np.float32)
        else:
            with torch.no_grad():
                a = actor.sample(torch.as_tensor(obs)[None])[0][0].numpy()
        obs2, r, term, trunc, info = env.step(a)
        i = step % size
        obs_b[i], next_b[i], act_b[i] = obs, obs2, np.asarray(info.get("action", a))
        rew_b[i], done_b[i] = r * cfg.reward_scale, float(term)
        n_stored = min(n_stored + 1, size)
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
            obs, _info = env.reset()
        if step >= cfg.learning_starts and step % cfg.train_frequency == 0:
            j = rng.integers(0, n_stored, size=cfg.batch_size)
            o, a_, r_ = (
                torch.from_numpy(obs_b[j]),
                torch.from_numpy(act_b[j]),
                torch.from_numpy(rew_b[j]),
            )
            o2, d = torch.from_numpy(next_b[j]), torch.from_numpy(done_b[j])
            alpha = log_alpha.exp().detach()
            with torch.no_grad():
                a2, logp2, _ = actor.sample(o2)
                x2 = torch.cat([o2, a2], 1)
                q_next = torch.min(targets[0](x2), targets[1](x2)).squeeze(1) - alpha * logp2
                y = r_ + cfg.gamma * (1.0 - d) * q_next
            x = torch.cat([o, a_], 1)
            q_loss = sum(nn.functional.mse_loss(q(x).squeeze(1), y) for q in qs)
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()
            if step % cfg.policy_frequency == 0:
                pi, logp, _ = actor.sample(o)
                xp = torch.cat([o, pi], 1)
                a_loss = (alpha * logp - torch.min(qs[0](xp), qs[1](xp)).squeeze(1)).mean()
                a_opt.zero_grad()
                a_loss.backward()
                a_opt.step()
                alpha_loss = -(log_alpha.exp() * (logp.detach() + target_entropy)).mean()
                alpha_opt.zero_grad()
                alpha_loss.backward()
                alpha_opt.step()
            with torch.no_grad():
                for q, t in zip(qs, targets, strict=True):
                    for p, tp in zip(q.parameters(), t.parameters(), strict=True):
                        tp.mul_(1 - cfg.tau).add_(cfg.tau * p)
        if eval_env is not None and eval_every and (step + 1) % eval_every == 0:
            ev = evaluate(eval_env, greedy, eval_episodes)
            ev["env_steps"] = step + 1
            ev["wall_s"] = time.perf_counter() - start
            evaluations.append(ev)
            if keep_best and (best is None or ev["success"] >= best[0]):
                best = (ev["success"], copy.deepcopy(actor.state_dict()))
                best_at = step + 1
            if progress is not None:
                progress(step + 1, ev)
        if deadline_s is not None and time.perf_counter() - start > deadline_s:
            break
    if best is not None:
        actor.load_state_dict(best[1])
    wall = time.perf_counter() - start
    test = None
    if test_episodes and eval_env is not None:
        test = evaluate(eval_env, greedy, test_episodes, seed=TEST_SEED)
    return Result(actor, cfg, episodes, evaluations, step + 1, wall, best_at, test)


def throughput(env: gym.Env, cfg: Config, seconds: float) -> tuple[int, float]:
    """(env steps, wall s) of training for about `seconds` (updates included)."""
    big = Config(**{**asdict(cfg), "total_steps": 10_000_000})
    res = train(env, big, deadline_s=seconds)
    return res.env_steps, res.wall_s
