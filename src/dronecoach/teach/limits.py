"""What one request may cost the teach server, checked before the cost is paid.

- `wav_header`: a WAV body's format, rate, channels and length read from its header (a few
  bytes), so that a body the decoder would spend seconds and gigabytes on (a 3 MHz "WAV", a
  FLAC file sent as audio/wav) is refused in microseconds;
- `parse_json`: JSON with a nesting depth and a number range, so that no body reaches the
  parser's recursion limit or a float conversion that overflows;
- `WorkPool`: the expensive part of audio requests (decoding, recognition) runs on at most
  `workers` threads, with a short queue; a full queue answers 503 with Retry-After;
- `BodyTimeout`: ASGI middleware that gives every request body a deadline (408), so stalled
  uploads do not hold connections open.

Every refusal is an `HTTPError` with a status and a reason the page shows.
"""

from __future__ import annotations

import asyncio
import json
import math
import struct
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

MIN_RATE, MAX_RATE = 8000, 48000  # Hz
MAX_CHANNELS = 2
MAX_JSON_DEPTH = 8
MAX_INT_DIGITS = 18  # |n| < 10**18: every integer a client means, and exact as a float bound
MAX_ABS_NUMBER = 1e15
BODY_SECONDS = 10.0  # a request body must arrive within this many seconds of the request
# WAVE format tags and the sample widths (bits) each may use.
PCM, IEEE_FLOAT, EXTENSIBLE = 0x0001, 0x0003, 0xFFFE
WIDTHS = {PCM: (8, 16, 24, 32), IEEE_FLOAT: (32, 64)}


class HTTPError(Exception):
    """A refusal: HTTP status and a message for the person."""

    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None):
        super().__init__(message)
        self.status, self.message, self.headers = status, message, headers or {}


@dataclass(frozen=True)
class WavInfo:
    """What a WAV header says: format tag, sample rate, channels, bits, and the duration of
    the data it holds (the bytes present, whatever the header claims)."""

    format: int
    rate: int
    channels: int
    bits: int
    seconds: float


def wav_header(data: bytes, max_seconds: float, min_seconds: float = 0.0) -> WavInfo:
    """The header of a WAV body, checked: RIFF/WAVE, PCM or float samples, 8-48 kHz, at most
    two channels, `min_seconds`-`max_seconds` long. HTTPError 400 otherwise, before any
    sample is decoded."""
    if len(data) < 12 or data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise HTTPError(400, "the body is not a WAV file (RIFF/WAVE); send a 16 kHz mono WAV")
    pos, fmt, data_bytes = 12, None, None
    while pos + 8 <= len(data):
        cid, size = data[pos : pos + 4], struct.unpack_from("<I", data, pos + 4)[0]
        body = pos + 8
        if cid == b"fmt ":
            if size < 16 or body + 16 > len(data):
                raise HTTPError(400, "the WAV format chunk is cut short")
            fmt = struct.unpack_from("<HHIIHH", data, body)
            if fmt[0] == EXTENSIBLE and size >= 40 and body + 26 <= len(data):
                sub = struct.unpack_from("<H", data, body + 24)[0]
                fmt = (sub, *fmt[1:])
        elif cid == b"data":
            data_bytes = min(size, len(data) - body)  # streamed WAVs claim 0xFFFFFFFF
            break
        pos = body + size + (size & 1)
    if fmt is None or data_bytes is None:
        raise HTTPError(400, "the WAV file has no format or no data chunk")
    tag, channels, rate, _, _, bits = fmt
    if tag not in WIDTHS or bits not in WIDTHS[tag]:
        raise HTTPError(
            400, f"WAV samples of format {tag:#06x} at {bits} bits; send PCM or float samples"
        )
    if not MIN_RATE <= rate <= MAX_RATE:
        raise HTTPError(
            400,
            f"the WAV sample rate is {rate} Hz; accepted {MIN_RATE}-{MAX_RATE} Hz (16 kHz best)",
        )
    if not 1 <= channels <= MAX_CHANNELS:
        raise HTTPError(400, f"the WAV has {channels} channels; send mono (or stereo)")
    seconds = data_bytes / (channels * bits // 8) / rate
    if seconds > max_seconds:
        raise HTTPError(400, f"the audio is {seconds:.1f} s long; at most {max_seconds:g} s")
    if seconds < min_seconds:
        raise HTTPError(
            400, f"the audio is {seconds * 1000:.0f} ms long; at least {min_seconds:g} s"
        )
    return WavInfo(tag, rate, channels, bits, seconds)


def _json_depth(text: str) -> int:
    """The deepest nesting of [ and { outside strings (the parser would recurse that deep)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_JSON_DEPTH:
                    return deepest
        elif ch in "]}":
            depth -= 1
    return deepest


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise HTTPError(400, f"the number {text[:24]}... is out of range")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or abs(value) > MAX_ABS_NUMBER:
        raise HTTPError(400, f"the number {text[:24]} is out of range (at most {MAX_ABS_NUMBER:g})")
    return value


def _constant(name: str) -> Any:
    raise HTTPError(400, f"{name} is not a JSON number")


def parse_json(body: bytes) -> dict[str, Any]:
    """A request body as a JSON object; HTTPError 400 with the reason for anything else
    (not UTF-8, not JSON, nested deeper than MAX_JSON_DEPTH, a number out of range, NaN)."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise HTTPError(400, "the body is not UTF-8 text") from None
    if _json_depth(text) > MAX_JSON_DEPTH:
        raise HTTPError(400, f"the JSON is nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        data = json.loads(text, parse_int=_int, parse_float=_float, parse_constant=_constant)
    except ValueError as exc:
        raise HTTPError(400, f"the body is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise HTTPError(400, "the body must be a JSON object")
    return data


class WorkPool:
    """At most `workers` jobs at once on their own threads, at most `queue` more waiting;
    beyond that `run` raises HTTPError 503 with Retry-After (the client tries again)."""

    def __init__(self, workers: int = 2, queue: int = 4, retry_after: int = 1):
        self.workers, self.limit, self.retry_after = workers, workers + queue, retry_after
        self._executor = ThreadPoolExecutor(workers, thread_name_prefix="dronecoach-audio")
        self.active = 0  # admitted (running or waiting); touched only on the event loop

    async def run(self, fn, *args):
        if self.active >= self.limit:
            raise HTTPError(
                503,
                f"busy: {self.active} audio requests in progress; try again shortly",
                {"Retry-After": str(self.retry_after)},
            )
        self.active += 1
        try:
            return await asyncio.get_running_loop().run_in_executor(self._executor, fn, *args)
        finally:
            self.active -= 1

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)


class BodyTimeout:
    """ASGI middleware: the body of an HTTP request must arrive within `seconds` of the
    request's start; a read past the deadline raises HTTPError 408 in the endpoint (whose
    handler answers it), so a stalled upload frees its connection."""

    def __init__(self, app, seconds: float = BODY_SECONDS):
        self.app, self.seconds = app, seconds

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        deadline = time.monotonic() + self.seconds
        complete = False

        async def timed_receive():
            nonlocal complete
            if complete:  # the body is in; later reads wait for a disconnect, untimed
                return await receive()
            left = deadline - time.monotonic()
            try:
                message = await asyncio.wait_for(receive(), max(left, 0.001))
            except TimeoutError:
                raise HTTPError(
                    408, f"the request body did not arrive within {self.seconds:g} s"
                ) from None
            complete = message["type"] != "http.request" or not message.get("more_body", False)
            return message

        return await self.app(scope, timed_receive, send)
