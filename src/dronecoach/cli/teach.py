"""`dronecoach teach`: a person advises a learning drone live, from a page in the browser."""

from __future__ import annotations

import argparse
import signal
import socket
import sys
import threading
from pathlib import Path

from dronecoach.cli.speech import add_recognizer_option
from dronecoach.errors import UserError


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "teach",
        help="teach a drone yourself: live trainer in the browser (voice, buttons, keys)",
        description="Start a local web page where you advise a learning drone by voice, "
        "buttons or keys; the session is saved under --out.",
    )
    p.add_argument("--scenario", default="pillars", help="open, pillars, house or a map file")
    p.add_argument("--lang", default="en", help="speech language (en, es; default en)")
    p.add_argument("--port", type=int, default=8765, help="port (0: any free one)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1; 0.0.0.0 or :: for every interface)",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="one more Host name the page may be reached by (repeatable); the machine's own "
        "names and addresses are allowed already",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("teach-sessions"),
        help="sessions folder; each session gets its own sub-folder",
    )
    p.add_argument(
        "--backend",
        choices=("grid", "physics", "flight"),
        default=None,
        help="grid or physics for the tabular agent (default grid); flight (UAVFlight-v0) for "
        "--agent dqn (its default)",
    )
    p.add_argument(
        "--agent",
        choices=("qlearning", "dqn"),
        default="qlearning",
        help="the learner a person teaches: the paper's tabular Q-learner (default) or a "
        "Double-DQN agent flying the drone (needs the deep extra)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--participant",
        metavar="ID",
        help="a participant ID the person chooses (e.g. P07; never a name): names the session "
        "folder and is kept in session.json, for `dronecoach study`",
    )
    p.add_argument(
        "--advice",
        default="both",
        choices=("both", "actions", "evaluations"),  # teach.session.ADVICE_TAKEN (kept light)
        help="what the person may give: both (default), actions (the paper's policy shaping "
        "condition) or evaluations (reward shaping); with one kind the other is refused and "
        "speech is judged as that kind",
    )
    p.add_argument("--speed", type=float, default=2.0, help="steps per second (default 2)")
    p.add_argument("--max-steps", type=int, default=None, help="step limit per episode")
    p.add_argument(
        "--record-dir",
        type=Path,
        default=None,
        help="where the recording tab saves LANG/COMMAND/NN.wav (default OUT/recordings)",
    )
    p.add_argument("--takes", type=int, default=3, help="recordings per command (default 3)")
    p.add_argument(
        "--max-takes",
        type=int,
        default=None,
        help="most recordings kept per language and command; more are refused (default 20)",
    )
    p.add_argument("--dictionary", default=None, help="extra dictionary TOML")
    add_recognizer_option(p)
    p.add_argument(
        "--no-baseline",
        action="store_true",
        help="skip the simulated-trainer comparison in report.md",
    )
    p.set_defaults(func=cmd_teach)


def _bind(host: str, port: int) -> socket.socket:
    if not 0 <= port <= 65535:
        raise UserError(f"--port must be within 0-65535, got {port}")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise UserError(f"cannot listen on {host}:{port}: {exc.strerror}; try --port 0") from None
    sock.listen(64)
    sock.set_inheritable(True)
    return sock


def cmd_teach(args: argparse.Namespace) -> int:
    from dronecoach.core.grid import load_scenario
    from dronecoach.speech.dictionary import load_dictionary

    # Everything a user can get wrong is checked before the server starts.
    load_scenario(args.scenario)
    dictionary = load_dictionary(args.dictionary)
    dictionary.require(args.lang)
    if args.takes < 1:
        raise UserError(f"--takes must be >= 1, got {args.takes}")
    from dronecoach.teach.server import MAX_TAKES

    max_takes = MAX_TAKES if args.max_takes is None else args.max_takes
    if max_takes < 1:
        raise UserError(f"--max-takes must be >= 1, got {max_takes}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    if args.max_steps is not None and args.max_steps < 1:
        raise UserError(f"--max-steps must be >= 1, got {args.max_steps}")
    from dronecoach.teach.session import _check_speed, check_participant

    _check_speed(args.speed)
    check_participant(args.participant)
    from dronecoach.teach.session import check_agent

    if args.backend is None:
        args.backend = "flight" if args.agent == "dqn" else "grid"
    check_agent(args.agent, args.backend)
    if args.agent == "dqn":
        from dronecoach.deep.experiment import check_framework

        check_framework()  # PyTorch installed? (found without importing it)
    sock = _bind(args.host, args.port)
    port = sock.getsockname()[1]

    import uvicorn

    from dronecoach.teach.listen import Listener
    from dronecoach.teach.report import baseline_curves, simulated_baseline, write_report
    from dronecoach.teach.server import LOOPBACK, allowed_hosts, create_app, new_token, urls
    from dronecoach.teach.session import open_session

    session = open_session(
        args.scenario,
        args.backend,
        args.out,
        args.lang,
        args.seed,
        args.speed,
        args.max_steps,
        participant=args.participant,
        agent=args.agent,
        advice=args.advice,
    )
    # The simulated-trainer comparison is of tabular agents on the grid: not for a flown DQN.
    args.no_baseline = args.no_baseline or args.agent == "dqn"
    listener = Listener(dictionary, recognizer=args.recognizer)
    token = new_token()
    app = create_app(
        session,
        listener,
        dictionary,
        args.lang,
        token,
        allowed_hosts(args.host, port, args.allow_host),
        args.record_dir or args.out / "recordings",
        args.takes,
        max_takes,
    )
    session.baseline_result = None

    warmed = threading.Event()

    def background() -> None:
        try:
            listener.warm_up(args.lang)
        finally:
            warmed.set()
        if not args.no_baseline:
            session.baseline_result = simulated_baseline(args.scenario)
            session.baseline = baseline_curves(session.baseline_result)

    config = uvicorn.Config(
        app,
        log_level="warning",
        ws_max_size=4096,
        timeout_graceful_shutdown=2,
        lifespan="off",
        access_log=False,
        limit_concurrency=64,  # more open connections at once get 503
        timeout_keep_alive=5,
    )
    server = uvicorn.Server(config)

    # Ctrl-C or SIGTERM asks the server to stop instead of raising KeyboardInterrupt wherever
    # the main thread is: an interrupt in the middle of an import could leave that module's
    # import lock held, and the helper thread importing the recogniser then waits forever
    # (seen: a Ctrl-C right after start-up hung while Whisper warmed up). uvicorn installs its
    # own handlers while it runs and re-raises the signal to this one when it stops.
    def request_stop(signum, frame) -> None:
        server.should_exit = True

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    helper = threading.Thread(target=background, name="teach-baseline", daemon=True)
    helper.start()
    session.start()
    try:
        links = urls(args.host, port, token, args.allow_host)
        if args.host.strip("[]") not in LOOPBACK:
            print(
                f"warning: listening on {args.host}, reachable from other machines (the page "
                "still needs its token)",
                file=sys.stderr,
            )
        print(f"dronecoach teach: open {links[0]}", flush=True)
        for link in links[1:]:
            print(f"  or {link}", flush=True)
        print(f"saving the session to {session.folder}/ (Ctrl-C to end)", flush=True)
        if not server.should_exit:  # (a signal before this point: do not start serving)
            server.run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
        session.save()
        # A recogniser still loading in the helper thread must finish before the interpreter
        # exits (CTranslate2 aborts the process when its thread is torn down mid-call).
        warmed.wait(timeout=120)
        if not args.no_baseline:
            helper.join(timeout=120)
        path = write_report(session)
        print(f"wrote {path.parent}/: {', '.join(written_files(path.parent))}", flush=True)
    return 0


def written_files(folder: Path) -> list[str]:
    """Every file a session wrote into its folder, by name (the "wrote" line)."""
    return sorted(p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))
