"""`dronecoach fly` (a greedy policy flown by the simulated quadrotor, as a GIF and a plot) and
`dronecoach calibrate` (the physics backend's outcome distribution as a transition file)."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from dronecoach.cli.options import add_executor_options, executor_settings
from dronecoach.errors import UserError
from dronecoach.output_folder import check_writable
from dronecoach.physics import WIND_LEVELS

DEFAULT_TRAIN_EPISODES = 300
DEFAULT_ROLLOUTS = 200


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the `fly` and `calibrate` sub-commands."""
    add_calibrate(subparsers)
    p = subparsers.add_parser(
        "fly",
        help="fly a greedy policy on the MuJoCo physics backend; write an animation and a plot",
        description=(
            "Fly the greedy policy of a trainer Q-table (.npz written by dronecoach.learning.trainer.save_q) "
            "with the simulated quadrotor, or first train one quickly on the grid. Writes "
            "fly.gif (or .mp4), trajectory.png and flight.json into --out."
        ),
    )
    p.add_argument("--scenario", default="pillars", help='"open", "pillars", "house" or a map file')
    p.add_argument("--trainer", type=Path, help="trainer Q-table .npz; default: train one now")
    p.add_argument(
        "--train-episodes",
        type=int,
        default=DEFAULT_TRAIN_EPISODES,
        help=f"grid episodes when training a policy now (default {DEFAULT_TRAIN_EPISODES})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of training and of the flight")
    p.add_argument("--max-steps", type=int, default=60, help="discrete actions at most")
    p.add_argument("--out", type=Path, default=Path("runs/fly"), help="output folder")
    p.add_argument("--format", choices=("gif", "mp4"), default="gif", help="animation format")
    p.add_argument("--camera", choices=("overview", "top", "chase"), default="overview")
    p.add_argument("--fps", type=int, default=20, help="animation frames per second")
    p.add_argument(
        "--speed", type=float, default=2.0, help="playback speed relative to simulated time"
    )
    p.add_argument("--no-animation", action="store_true", help="only the plot (no rendering)")
    p.set_defaults(func=fly)


def fly(args: argparse.Namespace) -> int:
    import numpy as np

    from dronecoach.core.actions import ACTION_NAMES
    from dronecoach.core.grid import load_scenario
    from dronecoach.core.transitions import DEFAULT_MAX_STEPS, build_table
    from dronecoach.envs.uav_physics import UAVPhysicsEnv
    from dronecoach.learning.algorithm import greedy
    from dronecoach.learning.trainer import load_q
    from dronecoach.physics.media import animation_error, plot_trajectory, write_animation
    from dronecoach.physics.model import TIMESTEP

    if args.max_steps < 1 or args.fps < 1 or args.speed <= 0 or args.train_episodes < 1:
        raise UserError("--max-steps, --fps, --train-episodes must be >= 1 and --speed > 0")
    # Everything checkable before --out is touched: the map, the trainer file, the renderer
    # and the animation format's dependency.
    table = build_table(load_scenario(args.scenario))
    q = load_q(args.trainer, table) if args.trainer is not None else None
    if not args.no_animation:
        from dronecoach.physics.gl import renderer_error

        problem = animation_error(args.format) or renderer_error()
        if problem is not None:
            raise UserError(f"cannot render the animation: {problem}; or pass --no-animation")
    check_writable(args.out, 16 << 20)
    if q is not None:
        source = str(args.trainer)
    else:
        from dronecoach.learning.kernel import run_agent
        from dronecoach.learning.qlearning import QLearningConfig

        run = run_agent(
            table,
            np.random.default_rng(args.seed),
            args.train_episodes,
            DEFAULT_MAX_STEPS,
            QLearningConfig(),
        )
        q = run.q
        source = f"trained now on the grid: {args.train_episodes} episodes, seed {args.seed}"
    env = UAVPhysicsEnv(
        table=table,
        max_steps=args.max_steps,
        render_mode=None if args.no_animation else "rgb_array",
        camera=args.camera,
        render_size=(360, 480),
    )
    path: list[tuple[float, float, float]] = []
    frames: list[np.ndarray] = []
    captions: list[str] = []
    now = {"step": 0, "action": "-", "outcome": "-"}  # what the overlay says
    every = max(1, round(args.speed / (args.fps * TIMESTEP)))

    def sample() -> None:
        path.append(tuple(float(v) for v in env.flyer.data.qpos[:3]))
        if not args.no_animation and len(path) % every_path == 0:
            frames.append(env.render())
            captions.append(f"step {now['step']}  action: {now['action']}  last: {now['outcome']}")

    # Sample the path every 10 physics steps; a frame every `every` physics steps.
    env.flyer.hook, env.flyer.hook_every = sample, 10
    every_path = max(1, round(every / 10))
    s, info = env.reset(seed=args.seed)
    sample()
    steps, collisions, actions = 0, [], []
    t0 = time.perf_counter()
    terminated = truncated = False
    while not (terminated or truncated):
        a = greedy(q, s, 0.0)
        now.update(step=steps + 1, action=ACTION_NAMES[a].replace("_", " "))
        s, _, terminated, truncated, info = env.step(a)
        now["outcome"] = info["outcome"]
        sample()
        steps += 1
        actions.append(ACTION_NAMES[a])
        if info["collided"]:
            collisions.append(info["pose"]["position"][:2])
    wall = time.perf_counter() - t0
    env.close()
    end = "exit reached" if terminated else "exit not reached"
    if captions:
        captions[-1] = f"step {steps}  {end}"
    for _ in range(args.fps // 2 if frames else 0):
        frames.append(frames[-1])  # hold the last frame half a second
        captions.append(captions[-1])
    plot = plot_trajectory(
        table.grid,
        np.array(path),
        args.out / "trajectory.png",
        collisions,
        title=f"{table.grid.name}: greedy flight, {steps} actions, "
        + ("exit reached" if terminated else "exit not reached"),
    )
    outputs = {"plot": str(plot)}
    if not args.no_animation:
        outputs["animation"] = str(
            write_animation(frames, args.out / f"fly.{args.format}", args.fps, captions)
        )
    summary = {
        "scenario": table.grid.name,
        "policy": source,
        "actions": actions,
        "reached_exit": bool(terminated),
        "collisions": len(collisions),
        "sim_seconds": float(info["pose"]["time"]),
        "wall_seconds": wall,
        "final_pose": info["pose"],
        **outputs,
    }
    (args.out / "flight.json").write_text(
        json.dumps(summary, indent=2, default=lambda v: None if math.isinf(v) else v)
    )
    written = [*outputs.values(), str(args.out / "flight.json")]
    print(
        f"{table.grid.name}: {steps} actions, "
        f"{'reached the exit' if terminated else 'did not reach the exit'}, "
        f"{len(collisions)} collisions; wrote {', '.join(written)}"
    )
    return 0


def add_calibrate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="measure the physics backend's outcome distribution under wind as a transition file",
        description=(
            "Fly --rollouts flights of every state x action of a map with the MuJoCo backend "
            "under a wind level and write the measured distribution of (next state, outcome) "
            'as a transition file for the grid engine ([world] transitions = "FILE.npz").'
        ),
    )
    p.add_argument("--wind", required=True, choices=WIND_LEVELS, help="disturbance level")
    p.add_argument("--scenario", default="open", help='"open", "pillars" or a map file')
    p.add_argument(
        "--rollouts",
        type=int,
        default=DEFAULT_ROLLOUTS,
        help=f"flights per state x action (default {DEFAULT_ROLLOUTS})",
    )
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    add_executor_options(p)
    p.add_argument("--out", type=Path, required=True, metavar="FILE.npz", help="file to write")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=calibrate)


def calibrate(args: argparse.Namespace) -> int:
    import os

    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    if args.rollouts < 1:
        raise UserError(f"--rollouts must be >= 1, got {args.rollouts}")
    settings = executor_settings(args)
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    if args.out.suffix != ".npz":
        raise UserError(f"--out must name a .npz file, got {args.out}")
    if not args.out.parent.is_dir():
        raise UserError(f"--out: folder {args.out.parent} does not exist")
    if not os.access(args.out.parent, os.W_OK):
        raise UserError(f"--out: folder {args.out.parent} is not writable")
    from dronecoach.core.grid import load_scenario
    from dronecoach.core.transitions import build_table

    grid = load_scenario(args.scenario)

    from dronecoach.parallel import make_executor
    from dronecoach.physics.agreement import all_pairs
    from dronecoach.physics.calibrate import calibrate as measure_distribution

    table = build_table(grid)
    n_pairs = len(all_pairs(table))
    console = Console(stderr=True)
    progress = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("state x action"), TimeElapsedColumn(), TimeRemainingColumn(),
        console=console, disable=args.quiet,
    )  # fmt: skip
    t0 = time.perf_counter()
    with progress, make_executor(*settings) as executor:
        bar = progress.add_task(f"{grid.name} {args.wind}", total=n_pairs)
        cal = measure_distribution(
            grid, args.wind, args.rollouts, args.seed, executor,
            on_pairs=lambda n: progress.advance(bar, n),
        )  # fmt: skip
    wall = time.perf_counter() - t0
    # Written beside the target, then renamed: an interrupted run leaves no half file.
    partial = args.out.with_name(args.out.name + ".partial")
    cal.save(partial)
    partial.replace(args.out)
    k = cal.prob.shape[2]
    live = cal.samples > 0
    top = cal.prob[:, :, 0][live]
    print(
        f"{grid.name}, wind {args.wind}: {n_pairs} state x action pairs x {args.rollouts} "
        f"rollouts in {wall:.1f} s ({executor.workers} workers); up to {k} outcomes per pair, "
        f"most likely outcome {top.mean():.1%} on average (min {top.min():.1%}); "
        f"wrote {args.out}"
    )
    return 0
