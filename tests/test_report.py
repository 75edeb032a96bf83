"""The report's reference values and its claim check."""

import re
from pathlib import Path

import pytest

from dronecoach.experiment.report import PAPER_TABLE, claims

SEED = Path(__file__).resolve().parents[2] / "shared" / "seed" / "000_94342873eb72d253.txt"


@pytest.mark.skipif(
    not SEED.exists(), reason="the seed paper (../shared/seed) is not beside this checkout"
)
def test_paper_table_matches_the_seed_paper():
    text = SEED.read_text()
    table = text[text.index("tab:accuracy-dos") - 2000 : text.index("tab:accuracy-dos")]
    numbers = [float(x) for x in re.findall(r"&\s*(?:\\textbf\{)?([0-9]+\.[0-9])", table)]
    ours = [v for key in PAPER_TABLE for v in PAPER_TABLE[key]]
    assert numbers == ours


def row(scenario, condition, mean, std, received=None, steps=100):
    return {
        "scenario": scenario,
        "condition": condition,
        "mean_return": mean,
        "std_return": std,
        "mean_received_return": mean if received is None else received,
        "total_steps": steps,
    }


def test_claims_follow_the_numbers():
    summary = []
    for s in ("open", "pillars"):
        summary += [
            row(s, "autonomous", 900, 200, steps=1000 if s == "open" else 800),
            row(s, "policy_shaping", 950, 60),
            row(s, "reward_shaping", 905, 150, received=800),
            row(s, "policy_and_reward_shaping", 920, 40, steps=500),
        ]
    verdicts = [ok for _, ok, _ in claims(summary)]
    assert verdicts == [True, True, True, True, True]
    summary[1]["mean_return"] = 100  # open: policy shaping no longer best
    assert claims(summary)[0][1] is False


def test_confusion_figure_title_fits_the_figure(tmp_path, monkeypatch):
    """The 4 x 5 evaluation matrix is narrower than its title; the title must not be cut off."""
    import numpy as np

    from dronecoach import reporting
    from dronecoach.core.actions import EVALUATION_NAMES

    drawn = []
    real = reporting.save
    monkeypatch.setattr(reporting, "save", lambda fig, path: drawn.append(fig) or real(fig, path))
    title = "voice-mix-grammar-phoneme: evaluations (counts over the run)"
    m = np.arange(4 * 5).reshape(4, 5)
    reporting.plot_confusion(
        m, EVALUATION_NAMES, [*EVALUATION_NAMES, "nothing"], tmp_path / "c.png", title
    )
    (fig,) = drawn
    renderer = fig.canvas.get_renderer()
    box = fig.axes[0].title.get_window_extent(renderer)
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width, (box, fig.bbox)
