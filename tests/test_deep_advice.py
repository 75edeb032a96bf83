"""The advice wrappers are Algorithm 1's two doors: same trainer + same draws -> same advice
decisions (and the same Q-table) as the tabular learner; and they work under an agent from a
library nobody here wrote (Stable-Baselines3's DQN)."""

import numpy as np
import pytest

from dronecoach.channels import ChannelTable, DirectChannel, TableChannel
from dronecoach.core import build_table, load_scenario
from dronecoach.core.actions import Action
from dronecoach.deep.advice import PolicyShaping, RewardShaping, Shaping
from dronecoach.deep.trainers import PolicyTrainer
from dronecoach.envs import make_env
from dronecoach.envs.uav_flight import UAVFlightEnv, discrete_command
from dronecoach.learning import kernel as engine
from dronecoach.learning.algorithm import choose_action, update
from dronecoach.learning.qlearning import Learner, QLearningConfig
from dronecoach.learning.schedule import AdviceRate
from dronecoach.learning.trainer import Trainer

EPISODES, MAX_STEPS = 6, 120


@pytest.fixture(scope="module")
def trainer_q():
    table = build_table(load_scenario("open"))
    return engine.run_agent(table, np.random.default_rng(3), 5, 300, QLearningConfig()).q


def lossy_channel():
    """Sometimes another action, sometimes nothing: the channel's pick slot matters too."""
    actions = [[a, (a + 1) % 9, -1] for a in range(9)]
    evaluations = [[e, -1] for e in range(4)]
    return TableChannel(ChannelTable.from_lists(actions, evaluations), "lossy")


def reference(trainer, channel, ps, rs, seed):
    """The tabular learner (learning.qlearning.Learner) with its advisor."""
    env = make_env("grid", "open", max_steps=MAX_STEPS)
    cfg = QLearningConfig()
    learner = Learner(env, cfg, np.random.default_rng(seed), trainer, channel, None, ps, rs)
    before, out = 0, []
    for e in range(EPISODES):
        learner.begin_episode(e, before)
        while learner.t < MAX_STEPS and not learner.done:
            learner.act()
            learner.learn()
        st = learner.episode_stats()
        before += st.steps
        out.append(st)
    return learner.q, out


def wrapped(trainer, channel, ps, rs, seed):
    """Algorithm 1 without advice, on top of the wrapper that brings the advice."""
    env = Shaping(
        make_env("grid", "open", max_steps=MAX_STEPS), trainer, channel, ps, rs, seed=seed
    )
    cfg = QLearningConfig()
    q = np.zeros((env.observation_space.n, env.action_space.n))
    counts = []
    for _ in range(EPISODES):
        s, _info = env.reset()
        n_ps = n_rs = 0
        for _t in range(MAX_STEPS):
            a = choose_action(q, s, env.row, cfg.epsilon)
            s2, r, term, trunc, info = env.step(a)
            n_ps += info["advice"]["policy"] is not None
            n_rs += info["advice"]["reward"] is not None
            update(q, s, info["action"], r, s2, term, cfg.alpha, cfg.gamma)
            s = s2
            if term or trunc:
                break
        counts.append((n_ps, n_rs))
    return q, counts


@pytest.mark.parametrize(
    ("ps", "rs", "availability", "accuracy", "lossy"),
    [(0.15, 0.0, 1.0, 1.0, False), (0.0, 0.15, 1.0, 1.0, False), (0.3, 0.4, 0.7, 0.8, True)],
)
def test_same_draws_give_the_tabular_learners_advice(
    trainer_q, ps, rs, availability, accuracy, lossy
):
    trainer = Trainer(trainer_q, availability=availability, accuracy=accuracy)
    channel = lossy_channel() if lossy else DirectChannel()
    q_ref, stats = reference(trainer, channel, ps, rs, seed=11)
    q_wrap, counts = wrapped(trainer, channel, ps, rs, seed=11)
    assert counts == [(s.action_advice_intended, s.reward_advice_intended) for s in stats]
    assert sum(c[0] + c[1] for c in counts) > 0
    assert np.array_equal(q_ref, q_wrap)


def test_schedules_are_read_at_the_wrappers_episode_and_step(trainer_q):
    ramp = AdviceRate(np.zeros(EPISODES), ramp_steps=200, ramp_start=1.0, ramp_end=0.0)
    trainer = Trainer(trainer_q)
    q_ref, _ = reference(trainer, DirectChannel(), ramp, ramp, seed=5)
    q_wrap, counts = wrapped(trainer, DirectChannel(), ramp, ramp, seed=5)
    assert np.array_equal(q_ref, q_wrap)
    assert counts[0][0] > 0 and counts[-1] == (0, 0)


def test_policy_shaping_on_the_flight_executes_the_lifted_trainers_command(trainer_q):
    trainer = Trainer(trainer_q)
    env = PolicyShaping(UAVFlightEnv("open"), trainer, 1.0, DirectChannel())
    _obs, info = env.reset(seed=0)
    for _ in range(8):
        q = trainer_q[info["state"]]  # the cell and heading under the estimated position
        _obs, _r, term, _trunc, info = env.step(Action.STOP)
        assert info["advice"]["policy"] == (info["action"], info["action"])
        assert q[info["action"]] >= q.max() - 1e-9
        if term:
            break


def test_reward_shaping_replaces_the_reward_by_the_evaluation(trainer_q):
    env = RewardShaping(UAVFlightEnv("open", action_mode="continuous"), Trainer(trainer_q), 1.0)
    env.reset(seed=0)
    for _ in range(5):
        _obs, r, _term, _trunc, info = env.step(discrete_command(Action.FORWARD).astype(np.float32))
        intended, delivered = info["advice"]["reward"]
        assert intended == delivered == 2  # closer -> "well" under the outcome judge
        assert r == 1.0 and info["env_reward"] > 0


def test_a_policy_trainer_advises_its_greedy_command():
    env = PolicyShaping(UAVFlightEnv("open"), PolicyTrainer(lambda obs: Action.FORWARD), 0.5)
    env.reset(seed=0)
    seen = [env.step(Action.STOP)[4] for _ in range(20)]
    advised = [i for i in seen if i["advice"]["policy"] is not None]
    assert 0 < len(advised) < 20
    assert all(i["action"] == Action.FORWARD for i in advised)
    assert all(i["action"] == Action.STOP for i in seen if i["advice"]["policy"] is None)


def test_bad_rates_and_trainers_are_refused(trainer_q):
    with pytest.raises(ValueError, match="probability"):
        PolicyShaping(UAVFlightEnv("open"), Trainer(trainer_q), 1.5)
    with pytest.raises(TypeError, match="state"):
        PolicyShaping(UAVFlightEnv("open"), object(), 0.1)


def test_stable_baselines3_dqn_learns_through_the_wrappers(trainer_q):
    """An agent nobody here wrote, run unchanged: SB3's DQN on the advised flight env."""
    sb3 = pytest.importorskip("stable_baselines3")
    env = Shaping(
        UAVFlightEnv("open", time_limit=10.0),
        Trainer(trainer_q),
        DirectChannel(),
        policy_shaping=0.15,
        reward_shaping=0.15,
        seed=1,
    )
    seen = {"policy": 0, "reward": 0}

    class Count(sb3.common.callbacks.BaseCallback):
        def _on_step(self):
            for info in self.locals["infos"]:
                for k in seen:
                    seen[k] += info["advice"][k] is not None
            return True

    model = sb3.DQN("MlpPolicy", env, learning_starts=50, buffer_size=1000, seed=0, device="cpu")
    model.learn(300, callback=Count())
    n = env.total_steps
    assert n >= 300
    for k in seen:  # about 15 % of the steps, each kind
        assert 0.05 * n < seen[k] < 0.3 * n
