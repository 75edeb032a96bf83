"""The web app of `dronecoach teach`: the page, the HTTP API and the live-update WebSocket.

Security for a server on a person's machine (docs/teach.md):
- every request's `Host` must be this server's own address (defeats DNS rebinding);
- every state-changing request (POST) and the WebSocket must come from this page's `Origin`
  (or from no browser page at all: scripts send no Origin) and carry the session token, in
  the `X-Dronecoach-Token` header (WebSocket: `?token=`); reads need the token too;
- bodies are size-limited before they are read in full (JSON 4 kB, audio 5 MB), must arrive
  within `limits.BODY_SECONDS` (408), and are checked before they cost anything: JSON depth
  and number range, a WAV header's rate, channels and length (`limits`); audio work runs in a
  bounded pool (503 with Retry-After when it is full);
- a learner that failed stops the session visibly: advice answers 409 with the reason;
- no request-given string becomes a path: static files come from a fixed table, recordings are
  saved under names built from the dictionary's own language and command names.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import re
import secrets
import socket
import threading
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.websockets import WebSocketDisconnect

from dronecoach.errors import UserError
from dronecoach.speech.dictionary import COMMANDS, Dictionary
from dronecoach.teach.limits import BODY_SECONDS, BodyTimeout, HTTPError, WorkPool, parse_json
from dronecoach.teach.listen import Listener, decode_wav
from dronecoach.teach.session import SessionStopped, TeachSession

MAX_JSON_BYTES = 4096
MAX_AUDIO_BYTES = 5 * 1024 * 1024
MAX_TAKES = 20  # recordings kept per language and command (--max-takes)
AUDIO_TYPES = ("audio/wav", "audio/x-wav", "audio/wave", "audio/vnd.wave")
LIVE_INTERVAL = 0.05  # s between WebSocket checks for a new state (at most 20 updates/s)
STATIC = {"app.js": "text/javascript", "style.css": "text/css", "recorder.js": "text/javascript"}
TAKE_RE = re.compile(r"^(\d{2,})\.wav$")
SECURITY_HEADERS = {
    "Cache-Control": "no-store",
    "Referrer-Policy": "no-referrer",  # the page's URL holds the token
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
}


LOOPBACK = ("127.0.0.1", "localhost", "::1")
WILDCARD = ("0.0.0.0", "::", "")


def _bracket(name: str) -> str:
    return f"[{name}]" if ":" in name and not name.startswith("[") else name


def _addresses(name: str) -> set[str]:
    try:
        return {info[4][0].split("%")[0] for info in socket.getaddrinfo(name, None)}
    except (OSError, UnicodeError):
        return set()


def host_names(host: str, extra: Iterable[str] = ()) -> list[str]:
    """The names and addresses that reach a server bound to `host`: loopback's own names; for
    a wildcard (0.0.0.0, ::) also loopback and this machine's names and addresses; for another
    address that address and the machine's names that resolve to it; and `extra`
    (`--allow-host`). The first is the one to print first."""
    host = host.strip("[]")
    machine = [socket.gethostname(), socket.getfqdn()]
    if host in ("127.0.0.1", "localhost"):
        names = ["127.0.0.1", "localhost"]
    elif host == "::1":
        names = ["::1", "localhost"]
    elif host in WILDCARD:
        names = ["127.0.0.1", "localhost", *(["::1"] if host == "::" else [])]
        names += machine
        for m in machine:
            names += sorted(a for a in _addresses(m) if host == "::" or "." in a)
    else:
        names = [host]
        names += [m for m in machine if host in _addresses(m)]
    names += list(extra)
    out = []
    for n in names:
        n = n.strip().strip("[]").lower()
        if n and n not in out:
            out.append(n)
    return out


def allowed_hosts(host: str, port: int, extra: Iterable[str] = ()) -> set[str]:
    """The Host header values this server answers to ("name:port", IPv6 in brackets)."""
    return {f"{_bracket(n)}:{port}" for n in host_names(host, extra)}


def urls(host: str, port: int, token: str, extra: Iterable[str] = ()) -> list[str]:
    """The page's URLs that work for a server bound to `host` (addresses before names that
    may not resolve elsewhere: loopback first, then the machine's)."""
    names = host_names(host, extra)

    def rank(n: str) -> tuple[int, int]:
        try:
            ip = ipaddress.ip_address(n)
            return (0 if ip.is_loopback else 1, 0)
        except ValueError:
            return (0 if n == "localhost" else 2, 0)

    return [f"http://{_bracket(n)}:{port}/?token={token}" for n in sorted(names, key=rank)]


class HostCheck:
    """ASGI middleware: refuse any request or WebSocket whose Host is not ours (403)."""

    def __init__(self, app, hosts: Iterable[str]):
        self.app, self.hosts = app, {h.lower() for h in hosts}

    async def __call__(self, scope, receive, send):
        if scope["type"] in ("http", "websocket"):
            host = dict(scope["headers"]).get(b"host", b"").decode("latin-1").lower()
            if host not in self.hosts:
                if scope["type"] == "websocket":
                    await send({"type": "websocket.close", "code": 1008})
                    return
                body = json.dumps({"detail": f"host {host!r} is not this server"}).encode()
                await send(
                    {
                        "type": "http.response.start",
                        "status": 403,
                        "headers": [
                            (b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                        ],
                    }
                )
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)


def create_app(
    session: TeachSession,
    listener: Listener,
    dictionary: Dictionary,
    lang: str,
    token: str,
    hosts: Iterable[str],
    record_dir: Path,
    takes: int = 3,
    max_takes: int = MAX_TAKES,
    body_seconds: float = BODY_SECONDS,
    pool: WorkPool | None = None,
) -> Any:
    """The ASGI app (FastAPI wrapped in the Host check and the body deadline) serving one
    teaching session. Audio work runs in `pool` (default: 2 workers, 4 waiting)."""
    pool = pool or WorkPool()
    hosts = set(hosts)
    origins = {f"http://{h}" for h in hosts}
    page = resources.files("dronecoach.teach").joinpath("static", "index.html").read_text("utf-8")
    static = {
        name: resources.files("dronecoach.teach").joinpath("static", name).read_bytes()
        for name in STATIC
    }
    csp = (
        "default-src 'self'; connect-src 'self' "
        + " ".join(f"ws://{h}" for h in sorted(hosts))
        + "; img-src 'self' data:; style-src 'self'; script-src 'self'; frame-ancestors 'none'"
    )
    app = FastAPI(title="dronecoach teach", docs_url=None, redoc_url=None, openapi_url=None)

    @app.exception_handler(HTTPError)
    async def _http_error(request: Request, exc: HTTPError) -> JSONResponse:
        headers = {**SECURITY_HEADERS, **exc.headers}
        if exc.status == 408:
            headers["Connection"] = "close"
        return JSONResponse({"detail": exc.message}, exc.status, headers=headers)

    @app.exception_handler(SessionStopped)
    async def _stopped(request: Request, exc: SessionStopped) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, 409, headers=SECURITY_HEADERS)

    @app.exception_handler(UserError)
    async def _user_error(request: Request, exc: UserError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, 400, headers=SECURITY_HEADERS)

    def check_token(value: str | None) -> None:
        if not value or not secrets.compare_digest(value.encode(), token.encode()):
            raise HTTPError(403, "missing or wrong session token (X-Dronecoach-Token)")

    def check_origin(origin: str | None) -> None:
        if origin is not None and origin not in origins:
            raise HTTPError(403, f"cross-origin request from {origin!r} refused")

    def guard(request: Request) -> None:
        """A state-changing request: same origin (or none) and the token."""
        check_origin(request.headers.get("origin"))
        check_token(request.headers.get("x-dronecoach-token"))

    def guard_read(request: Request) -> None:
        check_origin(request.headers.get("origin"))
        check_token(request.headers.get("x-dronecoach-token") or request.query_params.get("token"))

    async def read_body(request: Request, limit: int) -> bytes:
        length = request.headers.get("content-length")
        if length is not None:
            if not length.isdigit():
                raise HTTPError(400, "bad Content-Length")
            if int(length) > limit:
                raise HTTPError(413, f"request body over {limit} bytes")
        chunks, size = [], 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                raise HTTPError(413, f"request body over {limit} bytes")
            chunks.append(chunk)
        return b"".join(chunks)

    async def read_json(request: Request) -> dict:
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise HTTPError(415, "send JSON with Content-Type: application/json")
        return parse_json(await read_body(request, MAX_JSON_BYTES))

    async def read_audio_body(request: Request) -> bytes:
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype not in AUDIO_TYPES:
            raise HTTPError(415, "send the recording as Content-Type: audio/wav")
        body = await read_body(request, MAX_AUDIO_BYTES)
        if not body:
            raise HTTPError(400, "the audio body is empty")
        from dronecoach.teach.limits import wav_header
        from dronecoach.teach.listen import MAX_SECONDS, MIN_SECONDS

        wav_header(body, MAX_SECONDS, MIN_SECONDS)  # microseconds: before the pool's queue
        return body

    def language(request: Request) -> str:
        value = request.query_params.get("lang", lang)
        if value not in dictionary.languages:
            raise HTTPError(
                400, f"unknown language {value!r}; use {', '.join(dictionary.languages)}"
            )
        return dictionary.languages[dictionary.languages.index(value)]

    def state() -> dict[str, Any]:
        out = session.snapshot()
        out["arena"] = arena
        out["lang"] = lang
        return out

    arena = session.arena()

    @app.get("/")
    async def index() -> Response:
        return Response(
            page,
            media_type="text/html",
            headers={**SECURITY_HEADERS, "Content-Security-Policy": csp},
        )

    @app.get("/static/{name}")
    async def static_file(name: str) -> Response:
        if name not in static:
            raise HTTPError(404, "no such file")
        return Response(static[name], media_type=STATIC[name], headers=SECURITY_HEADERS)

    @app.get("/api/state")
    async def get_state(request: Request) -> JSONResponse:
        guard_read(request)
        return JSONResponse(state(), headers=SECURITY_HEADERS)

    @app.get("/api/dictionary")
    async def get_dictionary(request: Request) -> JSONResponse:
        guard_read(request)
        return JSONResponse(
            {
                "lang": lang,
                "languages": list(dictionary.languages),
                "commands": list(COMMANDS),
                "phrases": {
                    lg: {c: list(p) for c, p in dictionary.phrases[lg].items()}
                    for lg in dictionary.languages
                },
                "takes": takes,
                "recorded": recorded_counts(),
            },
            headers=SECURITY_HEADERS,
        )

    def advice_reply(event, **extra) -> dict[str, Any]:
        return {
            "id": event.id,
            "command": event.command,
            "kind": event.kind,
            "status": event.status,
            "reason": event.reason,
            "applied": event.status in ("queued", "applied"),
            **extra,
        }

    @app.post("/api/advice")
    async def post_advice(request: Request) -> JSONResponse:
        guard(request)
        data = await read_json(request)
        command = data.get("command")
        source = data.get("source", "api")
        if not isinstance(command, str) or command not in COMMANDS:
            raise HTTPError(400, f"unknown command {command!r}; use one of {', '.join(COMMANDS)}")
        if source not in ("button", "key", "api"):
            raise HTTPError(400, f"unknown source {source!r}; use button, key or api")
        event = session.advise(command, source)
        return JSONResponse(advice_reply(event), headers=SECURITY_HEADERS)

    @app.post("/api/speech")
    async def post_speech(request: Request) -> JSONResponse:
        guard(request)
        lg = language(request)
        session.check_running()  # before the audio costs anything
        body = await read_audio_body(request)
        heard = await pool.run(listener.hear, body, lg, session.kind_taken)
        if heard["command"] is not None:
            event = session.advise(heard["command"], "voice", heard["text"], heard["confidence"])
        else:
            event = session.reject("voice", heard["text"], heard["confidence"], heard["reason"])
        reply = advice_reply(event, text=heard["text"], confidence=heard["confidence"])
        reply["command"] = heard["command"]
        reply["reason"] = event.reason
        return JSONResponse(reply, headers=SECURITY_HEADERS)

    @app.post("/api/hypothesis")
    async def post_hypothesis(request: Request) -> JSONResponse:
        """The browser route (the paper's): the browser's own recogniser (Web Speech API)
        sent the audio to its vendor's service; its text goes through the domain matcher."""
        guard(request)
        data = await read_json(request)
        text, lg = data.get("text"), data.get("lang", lang)
        if not isinstance(text, str) or len(text) > 200:
            raise HTTPError(400, 'give "text": the recogniser\'s hypothesis (at most 200 chars)')
        if not isinstance(lg, str) or lg not in dictionary.languages:
            raise HTTPError(400, f"unknown language {lg!r}; use {', '.join(dictionary.languages)}")
        heard = listener.hear_text(text, lg, session.kind_taken)
        if heard["command"] is not None:
            event = session.advise(heard["command"], "voice", text, heard["confidence"])
        else:
            event = session.reject("voice", text, heard["confidence"], heard["reason"])
        reply = advice_reply(event, text=text, confidence=heard["confidence"], route="browser")
        reply["command"] = heard["command"]
        reply["reason"] = event.reason
        return JSONResponse(reply, headers=SECURITY_HEADERS)

    @app.post("/api/control")
    async def post_control(request: Request) -> JSONResponse:
        guard(request)
        data = await read_json(request)
        action, speed = data.get("action"), data.get("speed")
        if action is None and speed is None:
            raise HTTPError(400, 'give "action" (pause, resume, step, reset) and/or "speed"')
        if speed is not None and (isinstance(speed, bool) or not isinstance(speed, int | float)):
            raise HTTPError(400, f"speed must be a number of steps per second, got {speed!r}")
        session.control(action, speed)
        return JSONResponse(
            {"paused": session.snapshot()["paused"], "speed": session.snapshot()["speed"]},
            headers=SECURITY_HEADERS,
        )

    @app.post("/api/save")
    async def post_save(request: Request) -> JSONResponse:
        guard(request)
        from dronecoach.teach.report import write_report

        await run_in_threadpool(session.save)
        path = await run_in_threadpool(write_report, session)
        return JSONResponse({"saved": path.name}, headers=SECURITY_HEADERS)

    def recorded_counts() -> dict[str, dict[str, int]]:
        out: dict[str, dict[str, int]] = {}
        for lg in dictionary.languages:
            counts = {c: len(_takes(record_dir / lg / c)) for c in COMMANDS}
            out[lg] = {c: n for c, n in counts.items() if n}
        return out

    @app.post("/api/record")
    async def post_record(request: Request) -> JSONResponse:
        guard(request)
        lg = language(request)
        command = request.query_params.get("command")
        if command not in COMMANDS:
            raise HTTPError(400, f"unknown command {command!r}; use one of {', '.join(COMMANDS)}")
        name = COMMANDS[COMMANDS.index(command)]  # the dictionary's own string, not the request's
        folder = record_dir / lg / name
        _check_cap(folder, max_takes)
        body = await read_audio_body(request)

        def decode_and_check():
            samples = decode_wav(body)
            why = listener.non_speech(samples, lg)
            if why is not None:
                raise HTTPError(422, f"not saved: no speech in the take ({why}); record it again")
            return samples

        samples = await pool.run(decode_and_check)
        path = await run_in_threadpool(_save_take, folder, samples, max_takes)
        return JSONResponse(
            {
                "saved": f"{lg}/{name}/{path.name}",
                "seconds": round(len(samples) / 16000, 3),
                "take": int(TAKE_RE.match(path.name).group(1)),
            },
            headers=SECURITY_HEADERS,
        )

    @app.websocket("/api/live")
    async def live(ws: WebSocket) -> None:
        try:
            check_origin(ws.headers.get("origin"))
            check_token(ws.query_params.get("token"))
        except HTTPError:
            await ws.close(code=1008)
            return
        await ws.accept()

        async def push() -> None:
            version = None
            while True:
                if session.version != version:
                    snap = state()
                    version = snap["version"]
                    await ws.send_json(snap)
                await asyncio.sleep(LIVE_INTERVAL)

        pusher = asyncio.create_task(push())
        try:
            # The page sends nothing; receiving notices a closed tab or a server shutdown.
            while (await ws.receive())["type"] != "websocket.disconnect":
                pass
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            pusher.cancel()

    return HostCheck(BodyTimeout(app, body_seconds), hosts)


def _takes(folder: Path) -> list[int]:
    if not folder.is_dir():
        return []
    return sorted(int(m.group(1)) for p in folder.iterdir() if (m := TAKE_RE.match(p.name)))


_SAVE_LOCK = threading.Lock()


def _check_cap(folder: Path, max_takes: int) -> None:
    n = len(_takes(folder))
    if n >= max_takes:
        raise HTTPError(
            409,
            f"{folder.parent.name}/{folder.name} already has {n} takes, the most kept "
            f"(--max-takes {max_takes}); delete some under {folder} to record more",
        )


def _save_take(folder: Path, samples, max_takes: int = MAX_TAKES) -> Path:
    """Save the next take NN.wav of a command (numbers continue across sessions), unless the
    command already has `max_takes`."""
    from dronecoach.speech.corpus import write_wav

    with _SAVE_LOCK:
        _check_cap(folder, max_takes)
        taken = _takes(folder)
        path = folder / f"{(taken[-1] if taken else 0) + 1:02d}.wav"
        write_wav(path, samples)
    return path


def new_token() -> str:
    return secrets.token_urlsafe(18)
