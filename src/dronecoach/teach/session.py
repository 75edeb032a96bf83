"""The live learner: Algorithm 1 stepped by a clock the page controls, advised by a person.

`learning.qlearning.Learner` is the reference learner, one agent running the paper's
Algorithm 1 one step at a time (`run_episode` is its loop). A step has two halves, so that a
person has time to judge it:

- `act()`: pick a_t, let the advisor replace it (policy advice), take it in the env;
- `learn()`: let the advisor replace r_t (evaluative advice), then the Q-update of step t.

`TeachSession` runs a `Learner` in a worker thread with a `HumanAdvisor` in the trainer's
place and a pacing gate between `act()` and `learn()`: the gate is the person's *evaluation
window* for step t (and the action window for step t+1). An evaluation given while the window
is open replaces r_t before the update; an action given then replaces a_{t+1}. Nothing of
Algorithm 1 changes: the person is a trainer that speaks when it likes (both shaping rates 1:
advice is due every step, and there is some when the person gave it), through the lossless
channel (buttons, keys) or after the speech pipeline (voice). See docs/teach.md.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import threading
import time
import traceback
from collections import deque
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from dronecoach.channels import DirectChannel
from dronecoach.core import draws
from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES
from dronecoach.core.rewards import ShapingRewards
from dronecoach.errors import UserError
from dronecoach.learning.algorithm import GREEDY_TOL
from dronecoach.learning.qlearning import (
    EpisodeStats,
    Learner,
    QLearningConfig,
)
from dronecoach.learning.trainer import Advice
from dronecoach.speech.dictionary import COMMANDS, index_of, kind_of

SOURCES = ("button", "key", "voice", "api")
# What a session takes (`teach --advice`): both kinds (the paper's policy + reward shaping
# condition, the default), or one, as the paper's policy shaping / reward shaping conditions
# give a trainer. With one kind, advice of the other is refused and speech is judged as that
# kind, as the voice experiment's channel judges it (docs/teach.md).
ADVICE_TAKEN: dict[str, str | None] = {
    "both": None,
    "actions": "action",
    "evaluations": "evaluation",
}
ADVICE_TAKEN_AS = {  # the same, as report.md says it: the paper's condition it is
    "both": "actions and evaluations (the paper's policy and reward shaping condition)",
    "actions": "actions only (the paper's policy shaping condition)",
    "evaluations": "evaluations only (the paper's reward shaping condition)",
}
MAX_QUEUED_ACTIONS = 4  # a person's actions wait at most this deep; more is refused, not lost
MIN_SPEED, MAX_SPEED = 0.1, 1000.0  # steps per second
TRAIL_POINTS = 500
LOG_TAIL = 30
TAUGHT = "taught"  # the condition name of a taught agent in episodes.csv
ERROR_FILE = "error.txt"  # the learner's traceback, when it failed


class SessionStopped(Exception):
    """The learner thread failed: the session takes no more advice (the server answers 409)."""


def atomic_write(path: Path, write) -> None:
    """`write(tmp)` to a temporary file of a unique name beside `path`, then rename it over
    `path`: a crash leaves the previous file, and two writers never share a temporary file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@dataclass
class AdviceEvent:
    """One piece of advice from the person, from arrival to its fate.

    status: "queued" (waiting for its step), "applied", "rejected" (never reached the agent:
    unrecognised, out of domain, nothing to evaluate, queue full), "replaced" (a later
    evaluation of the same step took its place) or "dropped" (the session ended first).
    """

    id: int
    time: float
    source: str
    command: str | None
    kind: str | None = None
    heard: str | None = None
    confidence: float | None = None
    status: str = "queued"
    reason: str | None = None
    episode: int | None = None
    step: int | None = None

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["time_iso"] = datetime.fromtimestamp(self.time, UTC).isoformat(timespec="milliseconds")
        return out


class HumanAdvisor:
    """The trainer's role in Algorithm 1, played by a person: same methods and `Advice` type as
    `dronecoach.learning.trainer.Trainer`, but the advice is what the person gave, in arrival
    order (actions queue, one per step; a later evaluation of the same step replaces an earlier
    one). Not thread-safe by itself: `TeachSession` holds its lock around every call."""

    def __init__(self) -> None:
        self.actions: deque[AdviceEvent] = deque()
        self.evaluation: AdviceEvent | None = None
        self.applied: list[AdviceEvent] = []  # consumed by the last advise_* call(s)
        self.finished: list[AdviceEvent] = []  # replaced ones, to log

    def offer(self, event: AdviceEvent, step_held: bool) -> None:
        """Queue a piece of advice, or mark it rejected with the reason."""
        if event.kind == "action":
            if len(self.actions) >= MAX_QUEUED_ACTIONS:
                event.status, event.reason = "rejected", "too many actions waiting"
            else:
                self.actions.append(event)
        elif not step_held:
            event.status, event.reason = "rejected", "no step to evaluate yet"
        else:
            if self.evaluation is not None:
                self.evaluation.status = "replaced"
                self.evaluation.reason = f"replaced by advice {event.id}"
                self.finished.append(self.evaluation)
            self.evaluation = event

    def advise_action(self, s: int, u: np.ndarray, policy_shaping: float, channel) -> Advice | None:
        """Policy shaping: the person's oldest waiting action, if any."""
        if not self.actions:
            return None
        event = self.actions.popleft()
        self.applied.append(event)
        intended = index_of(event.command)
        return Advice(intended, channel.deliver_action(intended, u[draws.POLICY + draws.CHANNEL]))

    def advise_evaluation(
        self, s: int, a: int, outcome: int, u: np.ndarray, reward_shaping: float, channel
    ) -> Advice | None:
        """Reward shaping: the person's evaluation of this step, if one was given in time."""
        event, self.evaluation = self.evaluation, None
        if event is None:
            return None
        self.applied.append(event)
        intended = index_of(event.command)
        return Advice(
            intended, channel.deliver_evaluation(intended, u[draws.REWARD + draws.CHANNEL])
        )

    def drain(self) -> list[AdviceEvent]:
        """Everything still waiting (at the end of a session)."""
        out = [*self.actions, *([self.evaluation] if self.evaluation else [])]
        self.actions.clear()
        self.evaluation = None
        return out


def make_event(event_id: int, command: str, source: str, **extra) -> AdviceEvent:
    """An advice event for a command name; UserError for an unknown command or source."""
    if source not in SOURCES:
        raise UserError(f"unknown advice source {source!r}; use one of {', '.join(SOURCES)}")
    if command not in COMMANDS:
        raise UserError(f"unknown command {command!r}; use one of {', '.join(COMMANDS)}")
    return AdviceEvent(event_id, time.time(), source, command, kind_of(command), **extra)


class TeachSession:
    """A learner that a person teaches live, its pacing, and its files under `folder`.

    The worker thread runs episode after episode until `close()`; `advise`, `control` and
    `snapshot` may be called from any thread. Advice is applied in the order `advise` is called.
    """

    def __init__(
        self,
        env,
        folder: Path,
        meta: dict[str, Any],
        config: QLearningConfig | None = None,
        seed: int = 0,
        speed: float = 2.0,
        paused: bool = True,
        shaping: ShapingRewards | None = None,
        table=None,
        on_episode=None,
        deep=None,
    ):
        self.env, self.folder, self.meta = env, Path(folder), dict(meta)
        self.advice_taken = check_advice(self.meta.get("advice_taken", "both"))
        self.table = table if table is not None else getattr(env, "table", None)
        self.advisor = HumanAdvisor()
        rng = np.random.default_rng(seed)
        if deep is not None:  # a Double-DQN agent (deep.dqn.Config) on the flying drone
            from dronecoach.deep.learner import DeepLearner

            self.learner = DeepLearner(env, deep, rng, self.advisor, DirectChannel(), shaping)
        else:
            self.learner = Learner(
                env, config or QLearningConfig(), rng, self.advisor, DirectChannel(), shaping
            )
        self.on_episode = on_episode
        first = env.reset()[1] or {}
        self.physics = "pose" in first or "position" in first  # flown: draw the position
        self._cond = threading.Condition(threading.RLock())
        self._paused, self._speed, self._single = paused, _check_speed(speed), 0
        self._reset = self._stop = self._flying = False
        self._last_tick = time.monotonic()
        self._next_id = 1
        self.version = 0
        self.episodes: list[EpisodeStats] = []
        self.walls: list[float] = []
        self.trail: list[list[float]] = []
        self.log_tail: deque[AdviceEvent] = deque(maxlen=LOG_TAIL)
        self.counts = {"applied": 0, "rejected": 0}
        self.baseline: dict[str, list[float]] | None = None  # mean return per episode
        self.baseline_result = None  # the simulated-trainer ExperimentResult, once run
        self.folder.mkdir(parents=True, exist_ok=True)
        self._log = (self.folder / "advice.jsonl").open("a", encoding="utf-8")
        (self.folder / "session.json").write_text(json.dumps(self.meta, indent=2) + "\n")
        self._episode_t0 = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="dronecoach-teach", daemon=True)
        self._error: BaseException | None = None
        self.report_lock = threading.Lock()  # one report.md / figure writer at a time

    @property
    def kind_taken(self) -> str | None:
        """The one kind of advice this session takes (None: either)."""
        return ADVICE_TAKEN[self.advice_taken]

    # -- control, from any thread ------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def advise(
        self,
        command: str,
        source: str,
        heard: str | None = None,
        confidence: float | None = None,
    ) -> AdviceEvent:
        """Hand the learner one command (UserError if unknown, SessionStopped after a
        failure); returns its event."""
        with self._cond:
            self.check_running()
            event = make_event(self._next_id, command, source, heard=heard, confidence=confidence)
            self._next_id += 1
            if self.kind_taken is not None and event.kind != self.kind_taken:
                event.status = "rejected"
                event.reason = (f"this session takes {self.advice_taken} only "
                                f"(teach --advice {self.advice_taken})")  # fmt: skip
            else:  # while a step is being taken (flown), an evaluation judges that step
                self.advisor.offer(event, step_held=self.learner.held is not None or self._flying)
            for e in self.advisor.finished:
                self._record(e)
            self.advisor.finished.clear()
            self.log_tail.append(event)
            if event.status == "rejected":
                self._record(event)
            self._changed()
            return event

    def reject(
        self, source: str, heard: str | None, confidence: float | None, reason: str
    ) -> AdviceEvent:
        """Log advice that never reached the learner (e.g. speech out of domain)."""
        with self._cond:
            self.check_running()
            event = AdviceEvent(
                self._next_id,
                time.time(),
                source,
                None,
                None,
                heard,
                confidence,
                "rejected",
                reason,
            )
            self._next_id += 1
            self.log_tail.append(event)
            self._record(event)
            self._changed()
            return event

    def control(self, action: str | None = None, speed: float | None = None) -> None:
        """pause | resume | step (one step, then paused) | reset (end the episode now)."""
        if action not in (None, "pause", "resume", "step", "reset"):
            raise UserError(f"unknown control action {action!r}; use pause, resume, step or reset")
        with self._cond:
            self.check_running()
            if speed is not None:
                self._speed = _check_speed(speed)
            if action == "pause":
                self._paused = True
            elif action == "resume":
                self._paused, self._last_tick = False, time.monotonic() - 1.0 / self._speed
            elif action == "step":
                self._paused, self._single = True, self._single + 1
            elif action == "reset":
                self._reset = True
            self._changed()
            self._cond.notify_all()

    def close(self, timeout: float = 5.0) -> None:
        """Stop the worker, log advice still waiting as dropped, and close the log."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)
        with self._cond:
            for e in self.advisor.drain():
                e.status, e.reason = "dropped", "the session ended before its step"
                self._record(e)
            self._log.close()

    @property
    def error(self) -> str | None:
        """Why the learner stopped (None while it runs)."""
        exc = self._error
        return None if exc is None else f"{type(exc).__name__}: {exc}"

    def check_running(self) -> None:
        if self._error is not None:
            raise SessionStopped(
                f"the learner stopped with an error ({self.error}); the session is saved up "
                f"to its last complete episode in {self.folder}; end it with Ctrl-C"
            )

    def wait_version(self, version: int, timeout: float) -> int:
        """Block until the state changes past `version` (or timeout); the new version."""
        with self._cond:
            self._cond.wait_for(lambda: self.version != version, timeout)
            return self.version

    # -- the worker ----------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            lrn = self.learner
            while not self._stop:
                with self._cond:
                    lrn.begin_episode()
                    self.trail = [self._position(lrn.info)]
                    self._episode_t0 = time.perf_counter()
                    self._changed()
                gate = self._gate()
                if gate == "stop":
                    return
                if gate == "reset":
                    continue
                while True:
                    with self._cond:
                        a, row = lrn.choose()
                        self._mark_applied()
                        self._flying = True
                        self._changed()
                    # Outside the lock: a physics step is flown for a while, and the page,
                    # the API and advice must not wait for it.
                    lrn.take(a, row)
                    with self._cond:
                        self._flying = False
                        self.trail.append(self._position(lrn.info))
                        del self.trail[:-TRAIL_POINTS]
                        self._changed()
                    gate = self._gate()  # the person's evaluation window for this step
                    with self._cond:
                        lrn.learn()
                        self._mark_applied(lrn.t - 1)
                        self._changed()
                    if gate == "stop":
                        return
                    if lrn.done or gate == "reset":
                        self._end_episode()
                        break
        except BaseException as exc:
            self._failed(exc)

    def _failed(self, exc: BaseException) -> None:
        """The learner died: keep what it learned, and stop the session visibly (snapshot's
        `error`, SessionStopped for advice) instead of freezing with the server answering."""
        with self._cond:
            self._error, self._paused = exc, True
            for e in self.advisor.drain():
                e.status, e.reason = "dropped", f"the learner stopped: {self.error}"
                self._record(e)
            self._changed()
        text = "".join(traceback.format_exception(exc))
        try:
            (self.folder / ERROR_FILE).write_text(text, encoding="utf-8")
            self.save()
        except OSError:
            pass
        import sys

        print(f"dronecoach teach: the learner stopped:\n{text}", file=sys.stderr, flush=True)

    def _gate(self) -> str:
        """Wait for the next tick: 'go', 'reset' or 'stop'."""
        with self._cond:
            while True:
                if self._stop:
                    return "stop"
                if self._reset:
                    self._reset = False
                    return "reset"
                if self._single > 0:
                    self._single -= 1
                    return "go"
                if self._paused:
                    self._cond.wait()
                    continue
                period = 1.0 / self._speed
                now = time.monotonic()
                due = self._last_tick + period
                if now >= due:
                    self._last_tick = now if now - due > period else due
                    return "go"
                self._cond.wait(due - now)

    def _mark_applied(self, step: int | None = None) -> None:
        lrn = self.learner
        for e in self.advisor.applied:
            e.status = "applied"
            e.episode = len(self.episodes)
            e.step = lrn.t if step is None else step
            self._record(e)
        self.advisor.applied.clear()

    def _end_episode(self) -> None:
        with self._cond:
            self.episodes.append(self.learner.episode_stats())
            self.walls.append(time.perf_counter() - self._episode_t0)
            self.save()
            self._changed()
        if self.on_episode is not None:
            self.on_episode(self)

    # -- state and files -------------------------------------------------------------------------
    def _record(self, event: AdviceEvent) -> None:
        row = event.to_json()
        if event.status in self.counts:
            self.counts[event.status] += 1
        if not self._log.closed:
            self._log.write(json.dumps(row, ensure_ascii=False) + "\n")
            self._log.flush()

    def _changed(self) -> None:
        self.version += 1
        self._cond.notify_all()

    def _position(self, info: dict) -> list[float]:
        """Where the drone is, metres from the arena's south-west corner (flown, in physics)."""
        if "pose" in info or "position" in info:  # UAVPhysics-v0's pose, UAVFlight-v0's
            p = info["pose"]["position"] if "pose" in info else info["position"]
            return [round(float(p[0]), 3), round(float(p[1]), 3)]
        return [info["x"] + 0.5, info["y"] + 0.5]

    def save(self) -> None:
        """Write episodes.csv and q.npz: under the session's lock (one save at a time, and the
        learner waits, so the files hold one moment), each through a uniquely named temporary
        file renamed into place (a crash leaves the previous files)."""
        from dronecoach.experiment.results import EPISODE_COLUMNS, episode_rows, write_csv
        from dronecoach.learning.trainer import save_q

        with self._cond:
            agent = self.agent()
            rows = episode_rows([agent])
            atomic_write(
                self.folder / "episodes.csv", lambda tmp: write_csv(tmp, rows, EPISODE_COLUMNS)
            )
            if hasattr(self.learner, "save"):  # a network (deep.learner): its weights
                self.learner.save(self.folder)
            elif self.table is not None:
                # np.savez appends ".npz" to a name without it: the temporary name ends in it.
                fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".q.npz.", suffix=".npz")
                os.close(fd)
                try:
                    save_q(Path(tmp), agent.q, self.table)
                    os.replace(tmp, self.folder / "q.npz")
                finally:
                    Path(tmp).unlink(missing_ok=True)

    def agent(self, condition: str = TAUGHT) -> Any:
        """The complete episodes so far as an `experiment.tasks.AgentResult` (the row type
        of `dronecoach run`'s results)."""
        from dronecoach.experiment.tasks import AgentResult

        with self._cond:
            return AgentResult(
                self.meta.get("scenario_label", "custom"),
                condition,
                0,
                list(self.episodes),
                list(self.walls),
                self.learner.q.copy(),
            )

    def snapshot(self) -> dict[str, Any]:
        """The state the page shows (JSON-ready)."""
        with self._cond:
            lrn = self.learner
            info = lrn.info or {}
            q_row = lrn.q_row()
            held = lrn.held
            out = {
                "version": self.version,
                "episode": len(self.episodes),
                "step": lrn.t + (held is not None),
                "x": info.get("x"),
                "y": info.get("y"),
                "heading": info.get("heading"),
                "altitude": info.get("altitude"),
                "position": self.trail[-1] if self.trail else None,
                "return": lrn.env_return,
                "received_return": lrn.received_return,
                "paused": self._paused,
                "speed": self._speed,
                "last_action": ACTION_NAMES[held.a] if held else None,
                "last_outcome": info.get("outcome") if held else None,
                "last_reward": held.r if held else None,
                "evaluating": held is not None,
                "greedy_action": ACTION_NAMES[int(np.argmax(q_row))],
                "greedy_actions": [ACTION_NAMES[i] for i in _greedy_set(q_row)],
                "q": [round(float(v), 4) for v in q_row],
                "actions": list(ACTION_NAMES),
                "evaluations": list(EVALUATION_NAMES),
                "waiting": {
                    "actions": [e.command for e in self.advisor.actions],
                    "evaluation": self.advisor.evaluation.command
                    if self.advisor.evaluation
                    else None,
                },
                "curve": [e.env_return for e in self.episodes],
                "received_curve": [e.received_return for e in self.episodes],
                "baseline": self.baseline,
                "trail": list(self.trail),
                "advice": [e.to_json() for e in list(self.log_tail)[-12:]],
                "advice_counts": dict(self.counts),
                "physics": self.physics,
                "advice_taken": self.advice_taken,
                "error": self.error,
            }
            if self.physics and info.get("pose"):
                out["yaw"] = float(info["pose"]["yaw"])
            elif self.physics and "heading" in info and "position" in info:  # UAVFlight-v0
                out["yaw"] = float(self.env.unwrapped.yaw())
            return out

    def arena(self) -> dict[str, Any]:
        """The static map: size, pillars, walls and furniture with their heights (m), start
        and exit cells."""
        g = self.table.grid
        return {
            "width": g.width,
            "height": g.height,
            "start": list(g.start),
            "target": list(g.target),
            "pillars": sorted(list(p) for p in g.pillars),
            "obstacles": [
                {"x": x, "y": y, "kind": k.name, "bottom": k.bottom, "top": k.top}
                for x, y, k in g.boxes()
                if k.char != "#"
            ],
            "name": g.name,
        }


def _greedy_set(q_row: np.ndarray) -> list[int]:
    return [int(i) for i in np.flatnonzero(q_row >= q_row.max() - GREEDY_TOL)]


def _check_speed(speed: float) -> float:
    try:
        speed = float(speed)
    except (TypeError, ValueError):
        raise UserError(f"speed must be a number of steps per second, got {speed!r}") from None
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise UserError(f"speed must be within {MIN_SPEED:g}-{MAX_SPEED:g} steps/s, got {speed:g}")
    return speed


PARTICIPANT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,39}")


def check_participant(participant: str | None) -> str | None:
    """A participant ID the person chooses (a pseudonym: letters, digits, _ and -, at most 40
    characters); UserError otherwise. Nothing else about the person is stored."""
    if participant is None:
        return None
    if not PARTICIPANT_ID.fullmatch(participant):
        raise UserError(
            f"--participant {participant!r}: use 1-40 letters, digits, '_' or '-', starting "
            "with a letter or digit (a pseudonym such as P07, never a name)"
        )
    return participant


def check_advice(advice: str) -> str:
    """What a session takes (`ADVICE_TAKEN`); UserError for anything else."""
    if advice not in ADVICE_TAKEN:
        raise UserError(f"unknown --advice {advice!r}; use one of {', '.join(ADVICE_TAKEN)}")
    return advice


def session_folder(out: Path, participant: str | None = None) -> Path:
    """A new folder for this session under `out` (sessions never overwrite each other),
    named `<participant>-<stamp>` when the session has a participant ID."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    if participant:
        stamp = f"{participant}-{stamp}"
    folder = Path(out) / stamp
    n = 2
    while folder.exists():
        folder, n = Path(out) / f"{stamp}-{n}", n + 1
    return folder


def open_session(
    scenario: str | Path,
    backend: str,
    out: Path,
    lang: str,
    seed: int = 0,
    speed: float = 2.0,
    max_steps: int | None = None,
    participant: str | None = None,
    agent: str = "qlearning",
    advice: str = "both",
) -> TeachSession:
    """A new session of `scenario` on `backend`, saved in a fresh folder under `out`;
    `participant` (a chosen ID, `check_participant`) names it and is kept in session.json.
    `agent="dqn"` (backend "flight" only) teaches a Double-DQN agent flying UAVFlight-v0.
    `advice`: what the session takes (`ADVICE_TAKEN`: both, actions or evaluations)."""
    from dronecoach.core.grid import load_scenario
    from dronecoach.core.transitions import DEFAULT_MAX_STEPS
    from dronecoach.envs import make_env

    participant = check_participant(participant)
    check_advice(advice)
    check_agent(agent, backend)
    grid = load_scenario(scenario)  # a bad map fails here, before anything starts
    if agent == "dqn":
        from dronecoach.deep.learner import live_config
        from dronecoach.envs.uav_flight import UAVFlightEnv

        deep = live_config(seed)
        max_steps = max_steps or FLIGHT_MAX_STEPS
        env = UAVFlightEnv(scenario, time_limit=max_steps * 0.2)  # 0.2 s control steps
        learning = asdict(deep)
    else:
        deep = None
        max_steps = max_steps or DEFAULT_MAX_STEPS
        env = make_env(backend, scenario, max_steps=max_steps)
        learning = asdict(QLearningConfig())
    meta = {
        "participant": participant,
        "scenario": str(scenario),
        "scenario_label": grid.name,
        "backend": backend,
        "agent": agent,
        "advice_taken": advice,
        "lang": lang,
        "seed": seed,
        "max_steps": max_steps,
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "learning": learning,
        "shaping": asdict(ShapingRewards()),
    }
    if backend in ("physics", "flight"):
        env.reset(seed=seed)  # the wind and start jitter of this session
    return TeachSession(
        env, session_folder(out, participant), meta, seed=seed, speed=speed, deep=deep
    )


AGENTS = {"qlearning": ("grid", "physics"), "dqn": ("flight",)}  # agent: its backends
FLIGHT_MAX_STEPS = 300  # control steps of 0.2 s per episode: UAVFlight-v0's 60 s


def check_agent(agent: str, backend: str) -> None:
    """UserError unless the agent learns on that backend (a table needs cells, DQN flies)."""
    if agent not in AGENTS:
        raise UserError(f"unknown --agent {agent!r}; use one of {', '.join(AGENTS)}")
    if backend not in AGENTS[agent]:
        raise UserError(
            f"--agent {agent} learns on --backend {' or '.join(AGENTS[agent])}, not {backend}"
            + (" (pass --backend flight)" if agent == "dqn" else " (pass --agent dqn)")
        )
