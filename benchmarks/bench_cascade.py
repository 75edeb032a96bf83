"""A pocketsphinx-then-Whisper cascade, measured from both recognisers' cached decodings.

    L=en python benchmarks/bench_cascade.py        # after bench_whisper.py --protocol runs of
                                                   # both recognisers filled the cache

    L=es python benchmarks/bench_cascade.py --rule agree --held-out-every 1

Rule "first": pocketsphinx (grammar) first: its command is delivered when its confidence
reaches t; otherwise Whisper's judgement at the default threshold decides. Rule "agree":
Whisper first (its judgement at the default threshold); a clip Whisper rejects is
delivered only when pocketsphinx names the same command as Whisper's closest phrase with a
confidence of at least t (two recognisers agreeing rescue a rejection; neither alone can
deliver what Whisper does not hear). t is chosen on the tuning sets only (false rejection +
false acceptance, as `protocol.choose_threshold`); the other sets are then read at that t.
Nothing is decoded: clips missing from the cache are dropped (give the subsampling flags of
the runs that filled it).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
from pathlib import Path

import numpy as np

from dronecoach.speech import protocol as pr
from dronecoach.speech.config import default_cache_dir
from dronecoach.speech.dictionary import load_dictionary


def _cached_only() -> None:
    path = Path(__file__).with_name("bench_whisper.py")
    spec = importlib.util.spec_from_file_location("bench_whisper", path)
    bw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bw)
    bw._cached_only()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rule", choices=["first", "agree"], default="first")
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--held-out-every", type=int, default=4)
    ap.add_argument("--conditions-every", type=int, default=8)
    ap.add_argument("--human", default=None, help="the real human sets' root (bench_whisper)")
    ap.add_argument("--human-every", type=int, default=3)
    args = ap.parse_args()
    _cached_only()
    d = load_dictionary()
    lang = os.environ.get("L", "en")
    sets = {}
    for rec in ("pocketsphinx", "whisper"):
        got, _ = pr.build_sets(
            d, [lang], default_cache_dir(), (40.0,), args.conditions_every, None, rec,
            args.held_out_every, args.every, Path(args.human) if args.human else None,
            args.human_every,
        )  # fmt: skip
        sets[rec] = {s.name: s for s in got}
    names = [n for n in sets["whisper"] if n in sets["pocketsphinx"]]
    judged = {rec: {n: pr.judge(sets[rec][n], d) for n in names} for rec in sets}

    def delivered(n: str, t: float) -> list[str | None]:
        w, p = sets["whisper"][n], sets["pocketsphinx"][n]
        assert [c.path for c in w.clips] == [c.path for c in p.clips], n
        out = []
        for up, uw in zip(judged["pocketsphinx"][n], judged["whisper"][n], strict=True):
            if args.rule == "agree":
                if uw.command is not None and uw.confidence >= 0.5:
                    out.append(uw.command)
                elif up.command is not None and up.command == uw.command and up.confidence >= t:
                    out.append(up.command)
                else:
                    out.append(None)
            elif up.command is not None and up.confidence >= t:
                out.append(up.command)
            elif uw.command is not None and uw.confidence >= 0.5:
                out.append(uw.command)
            else:
                out.append(None)
        return out

    def figures(n: str, t: float) -> tuple[float, float | None]:
        """(correct %, false rejection %) of an in-domain set; (false acceptance %, None)."""
        s, out = sets["whisper"][n], delivered(n, t)
        if s.in_domain:
            right = np.mean([o == c.command for o, c in zip(out, s.clips, strict=True)])
            return 100 * right, 100 * np.mean([o is None for o in out])
        return 100 * np.mean([o is not None for o in out]), None

    tuning = [n for n in names if n.startswith("tuning") or n == "rejection (tuning)"]

    def cost(t: float) -> float:
        fr = np.mean([figures(n, t)[1] for n in tuning if sets["whisper"][n].in_domain])
        fa = np.mean([figures(n, t)[0] for n in tuning if not sets["whisper"][n].in_domain])
        return float(fr + fa)

    grid = np.round(np.linspace(0.3, 1.01, 72), 2)
    t = float(min(grid, key=lambda v: (round(cost(v), 9), v)))
    print(f"{lang}: cascade ({args.rule}) threshold {t:g} (tuning FR+FA {cost(t):.1f}; "
          f"Whisper alone {cost(1.01):.1f})")  # fmt: skip
    print("| set | clips | cascade | whisper alone |\n|---|---|---|---|")
    for n in names:
        c, w = figures(n, t), figures(n, 1.01)
        show = [f"{v[0]:.1f}" + ("" if v[1] is None else f" / FR {v[1]:.1f}") for v in (c, w)]
        print(f"| {n} | {len(sets['whisper'][n].clips)} | {show[0]} | {show[1]} |")


if __name__ == "__main__":
    main()
