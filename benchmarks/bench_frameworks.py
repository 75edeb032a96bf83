"""Framework choice for the deep agents (issue 19): one Double-DQN update step in PyTorch and in
JAX (+ optax), same network (14-128-128-9 MLP), batch 128, Adam, Huber loss, on this CPU.

Prints the import time and updates per second of whichever of torch / jax is installed in the
running interpreter (run it once in each environment; docs/deep.md has the numbers).

Run: .venv/bin/python benchmarks/bench_frameworks.py [--threads 2] [--updates 2000]
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import numpy as np


def torch_bench(threads: int, n: int, batch: np.ndarray) -> float:
    t = time.perf_counter()
    import torch
    from torch import nn

    print(f"torch {torch.__version__}: import {time.perf_counter() - t:.2f} s")
    torch.set_num_threads(threads)

    def net():
        return nn.Sequential(nn.Linear(14, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(),
                             nn.Linear(128, 9))  # fmt: skip

    q, target = net(), net()
    opt = torch.optim.Adam(q.parameters(), lr=5e-4)
    o = torch.from_numpy(batch)
    a = torch.zeros(len(batch), dtype=torch.int64)
    r = torch.zeros(len(batch))

    def update():
        with torch.no_grad():
            best = q(o).argmax(1, keepdim=True)
            y = r + 0.99 * target(o).gather(1, best).squeeze(1)
        loss = nn.functional.smooth_l1_loss(q(o).gather(1, a[:, None]).squeeze(1), y)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(50):
        update()
    t = time.perf_counter()
    for _ in range(n):
        update()
    return n / (time.perf_counter() - t)


def jax_bench(n: int, batch: np.ndarray) -> float:
    t = time.perf_counter()
    import jax
    import jax.numpy as jnp
    import optax

    print(f"jax {jax.__version__}: import {time.perf_counter() - t:.2f} s")

    def init(key):
        sizes = [14, 128, 128, 9]
        keys = jax.random.split(key, 3)
        return [(jax.random.normal(k, (m, n_)) / np.sqrt(m), jnp.zeros(n_))
                for k, m, n_ in zip(keys, sizes[:-1], sizes[1:], strict=True)]  # fmt: skip

    def apply(p, x):
        for w, b in p[:-1]:
            x = jax.nn.relu(x @ w + b)
        return x @ p[-1][0] + p[-1][1]

    params, target = init(jax.random.PRNGKey(0)), init(jax.random.PRNGKey(1))
    opt = optax.adam(5e-4)
    state = opt.init(params)
    o = jnp.asarray(batch)
    a = jnp.zeros(len(batch), jnp.int32)
    r = jnp.zeros(len(batch))

    @jax.jit
    def update(params, state):
        best = apply(params, o).argmax(1)
        y = r + 0.99 * jnp.take_along_axis(apply(target, o), best[:, None], 1)[:, 0]

        def loss(p):
            pred = jnp.take_along_axis(apply(p, o), a[:, None], 1)[:, 0]
            return optax.huber_loss(pred, jax.lax.stop_gradient(y)).mean()

        g = jax.grad(loss)(params)
        upd, state = opt.update(g, state)
        return optax.apply_updates(params, upd), state

    for _ in range(50):
        params, state = update(params, state)
    jax.block_until_ready(params)
    t = time.perf_counter()
    for _ in range(n):
        params, state = update(params, state)
    jax.block_until_ready(params)
    return n / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--updates", type=int, default=2000)
    a = p.parse_args()
    batch = np.random.default_rng(0).random((128, 14), dtype=np.float32)
    if importlib.util.find_spec("torch"):
        print(f"torch: {torch_bench(a.threads, a.updates, batch):.0f} DQN updates/s")
    if importlib.util.find_spec("jax"):
        print(f"jax:   {jax_bench(a.updates, batch):.0f} DQN updates/s (jit)")


if __name__ == "__main__":
    main()
