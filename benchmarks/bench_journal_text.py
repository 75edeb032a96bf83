"""What writing a chunk's journal lines and episodes.csv rows costs: the compiled pass
(`run_folder.batch_text`) against the per-agent Python text (`run_folder.agent_text`, the
baseline), timed in the same run on the same real agents, with the bytes checked equal.

    python benchmarks/bench_journal_text.py [--agents 200] [--chunk 500] [--repeat 5]

Trains the paper preset's agents (`agents` per condition: unadvised ones, then advised ones
taught by the best of them through the paper's channel), then formats them in chunks of
`--chunk` agents the way a worker does (`pack_batch`: journal lines and rows), both ways,
alternately, `--repeat` times; prints the best per-agent time of each and their ratio.
"""

from __future__ import annotations

import argparse
import time

from dronecoach.experiment.config import load_config
from dronecoach.experiment.protocol import build_channel, make_trainer, pick_trainer
from dronecoach.experiment.run_folder import agent_text, batch_text
from dronecoach.experiment.tasks import make_tasks, run_tasks


def trained(agents: int) -> list:
    cfg = load_config("paper").model_copy(update={"agents": agents})
    plain = [c for c in cfg.conditions if not c.advised]
    unadvised = run_tasks(make_tasks(cfg, plain))
    trainers = {s: make_trainer(cfg, pick_trainer(unadvised).q) for s in cfg.scenarios}
    advised = [c for c in cfg.conditions if c.advised]
    taught = run_tasks(make_tasks(cfg, advised, trainers, build_channel(cfg).channel.table()))
    return unadvised + taught


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=200, help="agents per condition")
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    agents = trained(args.agents)
    chunks = [agents[i : i + args.chunk] for i in range(0, len(agents), args.chunk)]
    batch_text("main", chunks[0][:2], set())  # Numba's cache loaded before the clock
    python = [[agent_text("main", a, False) for a in c] for c in chunks]
    compiled = [batch_text("main", c, set()) for c in chunks]
    assert python == compiled, "the two texts differ"
    best = {"agent_text": float("inf"), "batch_text": float("inf")}
    for _ in range(args.repeat):
        t0 = time.process_time()
        for c in chunks:
            [agent_text("main", a, False) for a in c]
        t1 = time.process_time()
        for c in chunks:
            batch_text("main", c, set())
        t2 = time.process_time()
        best["agent_text"] = min(best["agent_text"], t1 - t0)
        best["batch_text"] = min(best["batch_text"], t2 - t1)
    n = len(agents)
    print(f"{n:,} paper agents in chunks of {args.chunk}, best of {args.repeat} (CPU time)")
    for name, seconds in best.items():
        print(f"  {name:<32} {1e6 * seconds / n:7.1f} us an agent")
    print(f"  ratio agent_text / batch_text    {best['agent_text'] / best['batch_text']:7.2f} x")
    print("  (the same bytes: checked on every chunk)")


if __name__ == "__main__":
    main()
