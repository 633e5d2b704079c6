"""evaluate.py: conventional CLI, files written, the shared metrics per policy."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import evaluate  # noqa: E402


def test_help_and_bad_arguments_exit_codes(capsys):
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--help"])
    assert e.value.code == 0 and "--policies" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--seeds", "-1"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--env", "Nope-v0"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--env", "TruckRollover-v0", "--policies", "magic", "--quiet"])
    assert e.value.code == 2 and "unknown policies" in capsys.readouterr().err


def test_small_run_writes_table_csv_json_and_plot(tmp_path, capsys):
    rc = evaluate.main(
        [
            "--env",
            "TruckRollover-v0",
            "--policies",
            "none,feedback",
            "--seeds",
            "2",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "TruckRollover-v0" in out and "feedback" in out
    folder = tmp_path / "TruckRollover-v0"
    rows = json.loads((folder / "summary.json").read_text())
    by = {(r["policy"], r["scenario"]): r for r in rows}
    assert by[("none", "paper")]["failure"] == 1.0 and by[("feedback", "paper")]["failure"] == 0.0
    assert (
        by[("feedback", "random")]["episodes"] == 2.0
        and "return_ci95" in by[("feedback", "random")]
    )
    # per policy: paper, dbc (low-μ scenario where the DBC engages) and 2 random seeds
    assert len((folder / "episodes.csv").read_text().splitlines()) == 1 + 2 * 4
    assert by[("none", "dbc")]["failure"] == 1.0 and by[("feedback", "dbc")]["episodes"] == 1.0
    # every panel draws one colour per policy: none = C0, feedback = C1 (pixels, not file size)
    from test_plots import colour_pixels

    for c in ("C0", "C1"):
        assert colour_pixels(folder / "paper.png", c) > 300, c  # measured: 453 and 8k+


def test_off_paper_scenario_set_is_its_own_rows(tmp_path, capsys):
    """Issue 12: --param-randomization / --sensor-noise add a labelled randomized set."""
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--param-randomization", "0.6"])
    assert e.value.code == 2
    rc = evaluate.main(
        [
            "--env",
            "TruckRollover-v0",
            "--policies",
            "none",
            "--seeds",
            "1",
            "--param-randomization",
            "0.2",
            "--sensor-noise",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
            "--no-plots",
        ]
    )
    assert rc == 0
    rows = json.loads((tmp_path / "TruckRollover-v0" / "summary.json").read_text())
    scenarios = {r["scenario"] for r in rows}
    assert scenarios == {
        "paper",
        "dbc",
        "random",
        "random param_randomization=0.2,sensor_noise=1",
    }
