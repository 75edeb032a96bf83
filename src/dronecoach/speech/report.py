"""speech-report: how well the pipeline hears the corpus, beside the published reference.

Accuracy = share of clips whose matched command is the intended one (a rejection counts as
wrong). "recogniser alone" = the hypothesis is literally one of the command's phrasings.
"""

from __future__ import annotations

import json
import re
import statistics
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES
from dronecoach.reporting import plot_confusion
from dronecoach.speech.dictionary import Dictionary, index_of, kind_of, normalize_text
from dronecoach.speech.harness import ClipResult

# Contreras, Ayala & Cruz 2020 (Computers 9(3):75), cloud recogniser, human speakers.
REFERENCE = {"en": (74.8, 93.3), "es": (97.0, 100.0)}


def confusion_counts(results: Sequence[ClipResult], kind: str) -> np.ndarray:
    """Counts intended x delivered of one kind; last column = rejected."""
    n = len(ACTION_NAMES) if kind == "action" else len(EVALUATION_NAMES)
    m = np.zeros((n, n + 1), np.int64)
    for r in results:
        if kind_of(r.clip.command) != kind:
            continue
        got = n if r.command is None else index_of(r.command)
        m[index_of(r.clip.command), got] += 1
    return m


def accuracy(results: Sequence[ClipResult]) -> float:
    return 100.0 * sum(r.correct for r in results) / max(1, len(results))


def recogniser_alone(results: Sequence[ClipResult], dictionary: Dictionary) -> float:
    ok = sum(
        normalize_text(r.hypothesis.text) in dictionary.phrases[r.clip.lang][r.clip.command]
        for r in results
    )  # normalised: a free recogniser writes "Go back."
    return 100.0 * ok / max(1, len(results))


def figure_name(*parts: str) -> str:
    """A confusion figure's file name: the parts joined by '-', no spaces or other characters
    a shell or a markdown link would trip on ("40 dB" -> "40dB")."""
    slug = ("-".join(parts)).replace(" ", "")
    return "confusion-" + re.sub(r"[^A-Za-z0-9._+-]", "_", slug) + ".png"


def write_report(
    runs: dict[tuple[str, str, str, str], list[ClipResult]],
    dictionary: Dictionary,
    out: Path,
    command_line: str,
    open_runs: dict[tuple[str, str, str, str], list[ClipResult]] | None = None,
) -> Path:
    """runs[(lang, noise, mode, matcher)] = results; writes report.md, results.json, figures.
    `open_runs`: the same clips matched with threshold 0 (never rejecting), for comparison."""
    open_runs = open_runs or {}
    out.mkdir(parents=True, exist_ok=True)
    rows, speakers, latency = [], defaultdict(list), defaultdict(list)
    figures: list[tuple[str, str]] = []
    for key, res in sorted(runs.items()):
        lang, noise, mode, matcher = key
        rows.append({
            "language": lang, "noise": noise, "mode": mode, "matcher": matcher,
            "clips": len(res), "recogniser_alone": recogniser_alone(res, dictionary),
            "accuracy": accuracy(res),
            "accuracy_no_rejection": accuracy(open_runs[key]) if key in open_runs else None,
            "rejected": 100.0 * sum(r.command is None for r in res) / max(1, len(res)),
        })  # fmt: skip
        for spk in sorted({r.clip.speaker for r in res}):
            sub = [r for r in res if r.clip.speaker == spk]
            speakers[(lang, noise, mode, matcher)].append((spk, accuracy(sub), len(sub)))
        secs = [r.seconds for r in res if r.seconds > 0]
        if secs:
            latency[(lang, mode)].extend(secs)
        for kind, labels in (("action", ACTION_NAMES), ("evaluation", EVALUATION_NAMES)):
            name = figure_name(lang, noise, mode, matcher, kind)
            plot_confusion(
                confusion_counts(res, kind), labels, [*labels, "rejected"], out / name,
                f"{lang} {noise} {mode}+{matcher} ({kind}s)",
            )  # fmt: skip
            figures.append((f"{lang}, {noise}, {mode}+{matcher}, {kind}s", name))
    lines = [
        "# Speech report", "", f"Measured with `{command_line}`.", "",
        "| language | noise | decoding | matcher | clips | recogniser alone % | command accuracy % | rejected % | accuracy, threshold 0 % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        lines.append(
            f"| {r['language']} | {r['noise']} | {r['mode']} | {r['matcher']} | {r['clips']} | "
            f"{r['recogniser_alone']:.1f} | {r['accuracy']:.1f} | {r['rejected']:.1f} | "
            + ("-" if r["accuracy_no_rejection"] is None else f"{r['accuracy_no_rejection']:.1f}")
            + " |"
        )
    for lang, (alone, matched) in REFERENCE.items():
        lines.append(
            f"| {lang} | human speech | Google Cloud Speech | phoneme (Contreras et al. 2020) "
            f"| - | {alone:.1f} | {matched:.1f} | - | - |"
        )
    lines += ["", "## Per speaker (command accuracy %)", ""]
    for key, items in sorted(speakers.items()):
        lines.append(
            f"- {' / '.join(key)}: " + ", ".join(f"{s} {a:.0f} ({n})" for s, a, n in items)
        )
    lines += ["", "## Decoding CPU time per clip (clips decoded in this run)", ""]
    lines.append("| language | decoding | clips | median ms | mean ms | max ms |")
    lines.append("|---|---|---|---|---|---|")
    for (lang, mode), secs in sorted(latency.items()):
        ms = [1000 * s for s in secs]
        lines.append(
            f"| {lang} | {mode} | {len(ms)} | {statistics.median(ms):.1f} | "
            f"{statistics.fmean(ms):.1f} | {max(ms):.1f} |"
        )
    if not latency:
        lines.append("| (all results came from the cache) | | | | | |")
    lines += ["", "## Confusion matrices (rows: the command meant, normalised)", ""]
    lines += [f"![{title}]({name})" for title, name in figures]
    lines.append("")
    (out / "report.md").write_text("\n".join(lines), "utf-8")
    (out / "results.json").write_text(json.dumps({"rows": rows, "reference": REFERENCE}, indent=1))
    return out / "report.md"


def write_protocol_report(
    sets: list, dictionary: Dictionary, out: Path, threshold: float, skipped: Sequence[str] = ()
) -> list[str]:
    """The issue-10 protocol (`speech.protocol`): per language and set, accuracy on accepted
    clips, false rejection, correct, false acceptance; the threshold chosen on the tuning
    sets; the FA-vs-FR curve (`threshold-curve-LANG.png`). Returns the markdown lines and
    writes `protocol.json`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dronecoach.speech import protocol as pr

    out.mkdir(parents=True, exist_ok=True)
    lines = ["## Evaluation protocol (tuning / held-out / conditions / rejection)", ""]
    lines += [
        f"Threshold {threshold:g} (the default is the operating point chosen on the tuning "
        "sets only). Accuracy on accepted = delivered right / accepted; false rejection = "
        "in-domain clips rejected; correct = delivered right / all in-domain clips; false "
        "acceptance = rejection-set decodes (each clip as an action and as an evaluation) "
        "that became advice. In brackets: the 95 % Wilson interval over the set's clips (a "
        "rejection clip's two decodes count as one clip). As no kind = the same decodes "
        "judged against every phrase, as `listen` without --kind and `teach` judge: correct "
        "for an in-domain set, false acceptance for a rejection set (Whisper; pocketsphinx "
        "decodes with the kind's grammar, so it has none here).",
        "",
        "| language | recogniser | set | clips | accuracy on accepted % | false rejection % | correct % (95 % interval) | false acceptance % (95 % interval) | as no kind % (95 % interval) | CPU ms/clip |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    rows = []
    for lang, rec in sorted({(s.lang, s.recognizer) for s in sets}):
        mine = [s for s in sets if (s.lang, s.recognizer) == (lang, rec)]
        judged = [(s, pr.judge(s, dictionary)) for s in mine]
        for s, us in judged:
            m = pr.metrics(s, us, threshold)
            # as no kind: exact for a free recogniser (it hears the same whatever the kind);
            # pocketsphinx decoded each clip with its kind's grammar, so it has no such figure
            free = s.options.resolved == "whisper"
            none = pr.metrics(s, pr.judge(s, dictionary, as_kind=False), threshold) if free else {}
            secs = [t for t in s.seconds if t > 0]
            ms = f"{1000 * statistics.fmean(secs):.0f}" if secs else "cached"
            rows.append({"language": lang, "recognizer": rec, "set": s.name, "cpu_ms": ms, **m,
                         "no_kind": none})  # fmt: skip

            def f(key: str, m=m) -> str:
                if key not in m:
                    return "-"
                lo, hi = m.get(f"{key}_ci", (None, None))
                return f"{m[key]:.1f}" + (f" ({lo:.1f}-{hi:.1f})" if lo is not None else "")

            either = f("correct" if s.in_domain else "false_acceptance", none)
            lines.append(
                f"| {lang} | {rec} | {s.name} | {m['clips']} | {f('accuracy_on_accepted')} | "
                f"{f('false_rejection')} | {f('correct')} | {f('false_acceptance')} | {either} | "
                f"{ms} |"
            )
        fig, ax = plt.subplots(figsize=(5, 4))
        for pos, neg, style in (
            ("tuning 40 dB", "rejection (tuning)", "--"),
            ("held-out", "rejection (held-out)", "-"),
        ):
            p = next((x for x in judged if x[0].name == pos), None)
            n = next((x for x in judged if x[0].name == neg), None)
            if p is None or n is None or not p[0].clips:
                continue
            fr = [pr.metrics(p[0], p[1], t)["false_rejection"] for t in pr.THRESHOLDS]
            fa = [pr.metrics(n[0], n[1], t)["false_acceptance"] for t in pr.THRESHOLDS]
            ax.plot(fa, fr, style, label=f"{pos} vs {neg}")
            i = int(np.argmin(np.abs(pr.THRESHOLDS - threshold)))
            ax.plot([fa[i]], [fr[i]], "o", color=ax.lines[-1].get_color())
        ax.set_xlabel("false acceptance % (rejection set)")
        ax.set_ylabel("false rejection % (in-domain)")
        ax.set_title(f"{lang}, {rec}: threshold 0..1 (dot: {threshold:g})")
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 100)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"threshold-curve-{lang}-{rec}.png", dpi=110)
        plt.close(fig)
    chosen = {
        f"{lang} {rec}": pr.choose_threshold(
            [s for s in sets if s.recognizer == rec], dictionary, lang
        )
        for lang, rec in sorted({(s.lang, s.recognizer) for s in sets})
    }
    lines += [
        "",
        "Threshold minimising false rejection + false acceptance on the tuning sets: "
        + ", ".join(f"{k} {v:g}" for k, v in sorted(chosen.items()))
        + ". Curves: `threshold-curve-LANG-RECOGNISER.png`.",
    ]
    if skipped:
        lines.append(f"Held-out voices skipped (engine not installed): {', '.join(skipped)}.")
    kernels = None
    if any(s.recognizer != "pocketsphinx" for s in sets):  # Whisper heard some sets
        from dronecoach.speech.whisper import cpu_path

        kernels = cpu_path()
        lines.append(
            f"Whisper's CPU path: `{kernels}` (pinned: the same judgements on every CPU with "
            "AVX2; native or unpinned: this CPU's own; docs/voice.md, ninth and tenth passes)."
        )
    saved = {"threshold": threshold, "chosen": chosen, "rows": rows, "whisper_cpu_path": kernels}
    (out / "protocol.json").write_text(json.dumps(saved, indent=1))
    return [*lines, ""]
