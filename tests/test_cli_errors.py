"""evaluate.py and train.py: bad arguments are one line with exit code 2, checked before any
work; train.py leaves the shipped agents alone (issue 8 items 5, 14-17, 23's table cells)."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import evaluate  # noqa: E402
import train  # noqa: E402


def _exit(fn, argv, capsys):
    with pytest.raises(SystemExit) as e:
        fn(argv)
    return e.value.code, capsys.readouterr().err


@pytest.fixture
def no_episodes(monkeypatch):
    """Fail the test if evaluate.py starts an evaluation."""
    import vehgym.evaluation

    def boom(*a, **k):
        raise AssertionError("evaluate.py ran episodes before checking its arguments")

    monkeypatch.setattr(vehgym.evaluation, "evaluate", boom)


def test_item5_empty_policies_is_an_error(capsys, no_episodes):
    for bad in ("", " ", "pid,,mpc"):
        code, err = _exit(evaluate.main, ["--policies", bad], capsys)
        assert code == 2 and "--policies" in err


def test_item14_out_is_checked_before_the_evaluation(capsys, no_episodes, tmp_path):
    code, err = _exit(evaluate.main, ["--out", "/proc/forbidden", "--quiet"], capsys)
    assert code == 2 and "--out /proc/forbidden: cannot write there" in err
    assert "Traceback" not in err
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, err = _exit(evaluate.main, ["--out", str(blocker / "sub")], capsys)
    assert code == 2 and "cannot write" in err


def test_item14_seed_offset_and_unknown_policy_exit_2(capsys, no_episodes):
    code, err = _exit(evaluate.main, ["--seed-offset", "-5"], capsys)
    assert code == 2 and "--seed-offset must be >= 0" in err
    code, err = _exit(evaluate.main, ["--policies", "magic"], capsys)
    assert code == 2 and "unknown policies ['magic'] for every env" in err


def test_item14_policies_without_env_are_checked_per_env(tmp_path):
    args = evaluate._parse(["--policies", "pid", "--out", str(tmp_path)])
    assert args.env_ids == ["WheelSlip-v0"]  # pid belongs to WheelSlip only
    args = evaluate._parse(["--policies", "mpc", "--out", str(tmp_path)])
    assert {"TruckRollover-v0", "WheelSlip-v0"} <= set(args.env_ids)
    with pytest.raises(SystemExit):
        evaluate._parse(["--env", "TruckRollover-v0", "--policies", "pid", "--out", str(tmp_path)])


def test_item23_undefined_cells_print_a_dash_without_interval():
    row = {"policy": "sb3-ppo", "episodes": 20, "x": float("nan"), "x_ci95": float("nan")}
    assert evaluate._cell(row, "x") == "-"
    row = {"policy": "mpc", "episodes": 20, "x": 1.5, "x_ci95": float("nan")}
    assert evaluate._cell(row, "x") == "1.5"
    row = {"policy": "mpc", "episodes": 20, "x": 1.5, "x_ci95": 0.25}
    assert evaluate._cell(row, "x") == "1.5 ±0.25"


def test_item23_empc_line_is_readable():
    line = evaluate._empc_summary(
        {"regions": 1708.0, "paper_coverage": 1.0, "paper_distinct_regions": 39.0,
         "regions_in_section": 51.0, "qp_rows": 300.0}
    )  # fmt: skip
    assert line.startswith("explicit MPC: 1708 stored regions; paper scenario: 100.0 %")
    assert "regions_in_section" not in line and "qp_rows" not in line


# ------------------------------------------------------------------ train.py


BASE = ["--env", "TruckRollover-v0", "--algo", "ppo"]


@pytest.mark.parametrize(
    "extra,names",
    [
        (["--scenario", "nope"], "--scenario 'nope'"),
        (["--env-kwargs", "bogus=1"], "unknown argument(s) ['bogus']"),
        (["--hyperparams", "n_steps=abc"], "n_steps='abc' must be a number"),
        (["--hyperparams", "bogus_key=1"], "unknown key(s) ['bogus_key']"),
        (["--out", "/proc/forbidden"], "--out /proc/forbidden: cannot write there"),
    ],
)
def test_item15_every_bad_train_argument_is_one_line_and_exit_2(capsys, extra, names):
    code, err = _exit(train.parse_args, BASE + extra, capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("train.py: error: ") and names in err


def test_item16_default_output_is_a_fresh_run_folder_and_agents_needs_ship(tmp_path, capsys):
    agents = ROOT / "agents" / "TruckRollover-v0"
    before = {p.name: p.stat().st_mtime_ns for p in agents.iterdir()}
    code, err = _exit(train.parse_args, BASE + ["--out", str(ROOT / "agents")], capsys)
    assert code == 2 and "--ship" in err
    argv = BASE + [
        "--timesteps", "100", "--n-envs", "1", "--run-dir", str(tmp_path),
        "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress",
        "--hyperparams", "n_steps=64", "batch_size=32", "n_epochs=1",
    ]  # fmt: skip
    args = train.parse_args(argv)
    assert args.out is None and not args.ship
    model, record = train.train(args, argv)
    out = capsys.readouterr().out
    run = Path(record["run_dir"])
    assert run.parent.parent == tmp_path and (run / "ppo.zip").exists()
    assert {p.name: p.stat().st_mtime_ns for p in agents.iterdir()} == before
    # item 17: SB3 trains whole rollouts (64 x 1 steps): 100 -> 128, said in the first line
    assert out.splitlines()[0] == (
        "train.py: note: 100 timesteps -> 128 env steps: PPO collects whole rollouts of "
        "n_steps x n_envs = 64 x 1 = 64 steps (rounded up)"
    )
    assert record["timesteps"] == 128


def test_item17_rounding_rule_per_algorithm():
    assert train.effective_timesteps("ppo", {"n_steps": 512}, 8, 2048)[0] == 4096
    assert train.effective_timesteps("ppo", {"n_steps": 512}, 8, 4096)[0] == 4096
    assert train.effective_timesteps("a2c", {}, 4, 10)[0] == 20  # A2C's default n_steps is 5
    assert train.effective_timesteps("sac", {"train_freq": 1}, 3, 10)[0] == 12
    assert train.effective_timesteps("sac", {"train_freq": (1, "episode")}, 1, 10)[0] == 10
