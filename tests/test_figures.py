"""Every report figure drawn from small data, its labels read from the figure object (not
pixels): titles, units, what was averaged, shared axes, the colour bar, one name for
"rejected"; --figure-format and --dpi reach the files."""

import numpy as np
import pytest

from dronecoach import reporting
from dronecoach.experiment import compare, figures


@pytest.fixture
def drawn(monkeypatch):
    figs = []
    real = reporting.save

    def keep(fig, path):
        figs.append(fig)
        return real(fig, path)

    monkeypatch.setattr(reporting, "save", keep)
    monkeypatch.setattr(figures, "save", keep)
    return figs


def texts(fig):
    out = [fig._suptitle.get_text() if fig._suptitle else ""]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        out += [t.get_text() for t in ax.get_xticklabels() + ax.get_yticklabels()]
        legend = ax.get_legend()
        if legend:
            out += [t.get_text() for t in legend.get_texts()]
    for legend in fig.legends:
        out += [t.get_text() for t in legend.get_texts()]
    return " | ".join(out)


def curves():
    rng = np.random.default_rng(0)
    return {
        s: {
            c: (rng.normal(900, 50, (5, 6)), rng.normal(950, 50, (5, 6)))
            for c in ("autonomous", "both")
        }
        for s in ("open", "pillars")
    }


def test_learning_curves_share_y_show_the_trainer_and_say_what_is_averaged(tmp_path, drawn):
    trainer = {"open": np.linspace(500, 1000, 6)}
    figures.learning_curves(curves(), tmp_path / "lc.png", "exp", trainer)
    (fig,) = drawn
    text = texts(fig)
    assert "95 % interval of the mean" in text and "n = 5" in text
    assert "trainer (own curve)" in text and "both" in text
    assert "reward units" in text and "episode" in text
    lims = {ax.get_ylim() for ax in fig.axes}
    assert len(lims) == 1  # one y-range for every panel


def test_execution_time_has_intervals_and_units(tmp_path, drawn):
    per_agent = {
        (s, c): ([0.002, 0.003, 0.004], [900, 950, 1000])
        for s in ("open", "pillars")
        for c in ("a", "b")
    }
    figures.execution_time(per_agent, tmp_path / "t.png")
    text = texts(drawn[0])
    assert "(ms)" in text and "95 % interval" in text and "scenario" in text
    notes = [t.get_text() for t in drawn[0].axes[0].texts]
    assert any("timer noise" in n for n in notes)  # 2-4 ms per agent


def test_channel_comparison_draws_paired_differences(tmp_path, drawn):
    c = curves()
    figures.channel_comparison(
        c, c, {("open", "both"), ("pillars", "both")}, tmp_path / "c.png", "voice"
    )
    text = texts(drawn[0])
    assert "paired difference" in text and "voice − direct" in text and "open: both" in text


def test_confusion_is_row_normalised_with_a_colour_bar_and_rejected(tmp_path, drawn):
    m = np.array([[90, 5, 5], [1, 2, 97]])
    reporting.plot_confusion(m, ["up", "down"], ["up", "down", "nothing"], tmp_path / "m.png", "t")
    (fig,) = drawn
    assert len(fig.axes) == 2  # the matrix and its colour bar
    text = texts(fig)
    assert "rejected" in text and "nothing" not in text and "% of the row" in text
    image = fig.axes[0].images[0].get_array()
    assert np.allclose(image.sum(axis=1), 100)  # colour = share of the row
    assert "n=100" in text


def test_differences_figure(tmp_path, drawn):
    row = {
        "scenario": "open", "condition": "both", "reading": "return", "a": "A", "b": "B",
        "difference": 3.0, "difference_low": 1.0, "difference_high": 5.0,
    }  # fmt: skip
    compare.differences_figure([row], tmp_path / "d.png")
    text = texts(drawn[0])
    assert "Differences against A" in text and "95 % CI" in text and "open / both" in text


def test_figure_formats_and_dpi(tmp_path, monkeypatch):
    monkeypatch.setattr(reporting, "FORMATS", reporting.FORMATS)
    monkeypatch.setattr(reporting, "DPI", reporting.DPI)
    reporting.configure(["svg", "pdf"], 50)
    path = figures.learning_curves(curves(), tmp_path / "lc.png")
    assert {p.suffix for p in tmp_path.iterdir()} == {".png", ".svg", ".pdf"}
    from PIL import Image

    assert Image.open(path).size[0] == int(5.5 * 2 * 50)
    with pytest.raises(Exception, match="png, svg, pdf"):
        reporting.configure(["jpg"], 50)


def test_sweep_figures_one_scale_facets_and_ticks(tmp_path, drawn):
    from dronecoach.sweep.report import _heatmaps, _line_plot, _View
    from dronecoach.sweep.spec import parse_sweep

    plan = parse_sweep(
        {
            "name": "t",
            "seeds": 2,
            "base": "paper",
            "axes": {
                "scenario": ["open", "pillars"],
                "policy_shaping": [0.0, 0.15, 0.3],
                "reward_shaping": [0.0, 0.15],
                "trainer.accuracy": [0.5, 1.0],
            },
        },
        tmp_path,
    )
    rng = np.random.default_rng(0)
    rows = []
    for run in plan.runs:
        cell = dict(run.cell)
        rows.append(
            {**cell, "status": "ok", "mean_return": float(rng.normal(900 if cell["scenario"] == "open" else 600, 30)),
             "mean_steps": 50.0, "final_return": 900.0, "reached_rate": 1.0}
        )  # fmt: skip
    view = _View(plan, rows, tmp_path, "scenario", ["open", "pillars"])
    _heatmaps(view, "policy_shaping", "reward_shaping")
    heat = drawn[0]
    limits = {im.get_clim() for ax in heat.axes for im in ax.images}
    assert len(limits) == 1  # one colour scale for both scenarios
    assert "averaged over trainer.accuracy and seeds" in texts(heat)
    drawn.clear()
    _line_plot(view, "trainer.accuracy")
    line = drawn[0]
    text = texts(line)
    assert "policy_shaping=0.15, reward_shaping=0 " in text + " " and "pooled" not in text
    ticks = [t.get_text() for t in line.axes[0].get_xticklabels()]
    assert ticks == ["0.5", "1"]


def test_fit_figure_keys_colour_and_marker_in_a_legend(tmp_path, drawn):
    from types import SimpleNamespace

    from dronecoach.fit.report import plot_fit

    residuals = [
        SimpleNamespace(name=f"{s} / {c} / {w}", paper=900.0 + i, ours=905.0, low=890.0, high=920.0, inside=i % 2 == 0)
        for i, (s, c, w) in enumerate(
            (s, c, w) for s in ("open", "pillars") for c in ("autonomous", "policy_shaping") for w in ("mean", "std")
        )
    ]  # fmt: skip
    setting = SimpleNamespace(score=SimpleNamespace(table_residuals=residuals))
    plot_fit(setting, tmp_path / "fit.png", "fit: best")
    text = texts(drawn[0])
    assert "paper outside our interval" in text and "policy shaping" in text and "pillars" in text
    assert "hollow" not in text and "reward units" in text
