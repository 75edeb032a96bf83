"""The command line: a smoke run on a tiny config and clean errors."""

import csv

from dronecoach.cli import main

TINY = """
name = "tiny"
seed = 3
scenarios = ["open"]
agents = 3
episodes = 3

[[conditions]]
name = "autonomous"

[[conditions]]
name = "policy_shaping"
policy_shaping = 0.5
"""


def test_run_writes_the_run_folder(tmp_path, capsys):
    exp = tmp_path / "tiny.toml"
    exp.write_text(TINY)
    out = tmp_path / "run"
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    with (out / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["scenario"], r["condition"], r["agents"], r["episodes"]) for r in rows] == [
        ("open", "autonomous", "3", "3"),
        ("open", "policy_shaping", "3", "3"),
    ]
    for col in ("mean_return", "std_return", "ci95_low", "ci95_high", "mean_steps", "wall_seconds"):
        assert float(rows[0][col]) == float(rows[0][col])  # present and numeric
    assert (
        float(rows[0]["ci95_low"]) <= float(rows[0]["mean_return"]) <= float(rows[0]["ci95_high"])
    )
    report = (out / "report.md").read_text()
    assert "learning_curves.png" in report and "execution_time.png" in report
    assert (out / "learning_curves.png").stat().st_size > 10_000
    assert (out / "trainer_open.npz").exists()
    printed = capsys.readouterr().out
    assert "policy_shaping" in printed and "6 agents" in printed


def test_same_seed_same_numbers_from_the_cli(tmp_path):
    exp = tmp_path / "tiny.toml"
    exp.write_text(TINY)
    for name, workers in (("a", "1"), ("b", "2")):
        assert (
            main(["run", str(exp), "--out", str(tmp_path / name), "--quiet", "--workers", workers])
            == 0
        )
    strip = lambda p: [r.rsplit(",", 1)[0] for r in p.read_text().splitlines()]  # noqa: E731  (drop wall time)
    assert strip(tmp_path / "a" / "episodes.csv") == strip(tmp_path / "b" / "episodes.csv")


def test_user_errors_exit_2_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[agent]\nalhpa = 0.3\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'agent.alhpa'" in err and "Traceback" not in err
    assert main(["run", "no-such.toml"]) == 2
    assert "no such experiment file" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_backend_override_runs_the_physics_backend(tmp_path):
    exp = tmp_path / "tiny.toml"
    exp.write_text(
        'scenarios = ["open"]\nagents = 1\nepisodes = 1\nmax_steps = 15\n'
        '[[conditions]]\nname = "autonomous"\n'
    )
    for backend in ("grid", "physics"):
        out = tmp_path / backend
        assert main(["run", str(exp), "--backend", backend, "--out", str(out), "--quiet"]) == 0
        assert f'backend = "{backend}"' in (out / "config.toml").read_text()
        assert f"Backend **{backend}**" in (out / "report.md").read_text()
    strip = lambda p: [r.rsplit(",", 1)[0] for r in p.read_text().splitlines()]  # noqa: E731
    assert strip(tmp_path / "grid" / "episodes.csv") == strip(tmp_path / "physics" / "episodes.csv")
