"""A Ray executor: the `Executor` interface over a Ray cluster (local or existing).

Ray is an optional extra (`pip install 'dronecoach[ray]'`), imported only when this executor
is made. Without an address it starts a private local instance bound to 127.0.0.1 (no
dashboard) and shuts it down on `close`; with an address it joins that cluster and leaves it
running (`close` only disconnects). Each item becomes one Ray task, so callers ship *chunks*
of work: a Ray task costs about 1 ms, a grid agent run about 1 ms too.

A local instance needs an auth token. Left alone, Ray writes one to `~/.ray/auth_token` and
leaves it there; ours lives in a private temporary folder (`RAY_AUTH_TOKEN_PATH`) that `close`
removes, unless the user set a token (`RAY_AUTH_TOKEN`, `RAY_AUTH_TOKEN_PATH`) or turned
authentication off (`RAY_AUTH_MODE=disabled`).
"""

from __future__ import annotations

import atexit
import os
import secrets
import shutil
import tempfile
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from dronecoach.errors import UserError
from dronecoach.parallel.base import Executor, OnDone

LOOPBACK = "127.0.0.1"
INSTALL_HINT = "pip install 'dronecoach[ray]'"
MISSING = f"--executor ray needs Ray, which is not installed; install it with: {INSTALL_HINT}"


def import_ray(local: bool = False):
    """The ray module, or a UserError saying how to install it.

    local: we are about to start our own instance. Keep it on loopback: on Linux Ray otherwise
    advertises the machine's address and its servers listen on every interface. Ray reads the
    variable when first imported, hence here (never for a remote cluster: there the driver must
    advertise a reachable address).
    """
    if local:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise UserError(MISSING) from None
    return ray


TOKEN_VARS = ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH")
# One token per process: Ray's token loader keeps the first token a process reads.
_PROCESS_TOKEN = secrets.token_hex(32)


class _TemporaryToken:
    """An auth token for a local instance in a private temporary file, removed on `remove`."""

    def __init__(self) -> None:
        self.folder: str | None = None
        if any(os.environ.get(v) for v in TOKEN_VARS):
            return
        if os.environ.get("RAY_AUTH_MODE", "").lower() == "disabled":
            return
        self.folder = tempfile.mkdtemp(prefix="dronecoach-ray-")  # mode 0700
        path = os.path.join(self.folder, "auth_token")
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(_PROCESS_TOKEN)
        os.environ["RAY_AUTH_TOKEN_PATH"] = path
        atexit.register(self.remove)

    def remove(self) -> None:
        if self.folder is None:
            return
        if os.environ.get("RAY_AUTH_TOKEN_PATH", "").startswith(self.folder):
            del os.environ["RAY_AUTH_TOKEN_PATH"]
        shutil.rmtree(self.folder, ignore_errors=True)
        self.folder = None


def _apply(fn: Callable[[Any], Any], item: Any) -> Any:
    """The body of every Ray task (module level, so workers import it from the package)."""
    return fn(item)


class RayExecutor(Executor):
    """Runs items as Ray tasks; results in input order, `on_done` as each one finishes."""

    def __init__(self, address: str | None = None, workers: int | None = None):
        ray = import_ray(local=address is None)
        self._ray = ray
        self._owns = False
        self._token: _TemporaryToken | None = None
        if not ray.is_initialized():
            if address is None:
                from ray._private import ray_constants

                if ray_constants.ENABLE_RAY_CLUSTER:
                    warnings.warn(
                        "ray was imported before RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 was set: the "
                        "local Ray instance may listen on every interface; set the variable "
                        "before importing ray",
                        RuntimeWarning,
                        stacklevel=2,
                    )
                self._token = _TemporaryToken()
                try:
                    ray.init(
                        address="local",
                        num_cpus=workers,
                        include_dashboard=False,
                        _node_ip_address=LOOPBACK,
                        log_to_driver=False,
                        logging_level="WARNING",
                    )
                except BaseException:
                    self._token.remove()
                    raise
                self._owns = True
            else:
                try:
                    ray.init(address=address, log_to_driver=False, logging_level="WARNING")
                except (ConnectionError, RuntimeError) as exc:
                    raise UserError(f"cannot reach the Ray cluster at {address}: {exc}") from None
                self._owns = True  # our connection: close() disconnects, the cluster stays
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = workers or max(1, cpus)
        self._task = ray.remote(num_cpus=1)(_apply)

    def run(self, fn, items: Sequence[Any], on_done: OnDone | None = None) -> list[Any]:
        ray = self._ray
        refs = [self._task.remote(fn, item) for item in items]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(items)
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                if pending:
                    more, pending = ray.wait(pending, num_returns=len(pending), timeout=0)
                    ready += more
                for ref in ready:
                    i = index[ref]
                    results[i] = ray.get(ref)
                    if on_done:
                        on_done(i, results[i])
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        return results

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False
        if self._token is not None:
            self._token.remove()
