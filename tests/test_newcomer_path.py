"""What the README and docs tell a newcomer is true; the figures explain themselves (issue 8
items 18-20, 22, 23)."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
sys.path.insert(0, str(ROOT))


def test_item18_ci_runs_the_readme_main_job_and_the_readme_says_how():
    ci = (ROOT / ".ci" / "run").read_text()
    commands = [ln.strip() for ln in ci.splitlines() if ln.strip() and not ln.startswith("#")]
    assert any(c.startswith("python -m pytest") for c in commands)
    evals = [c for c in commands if c.startswith("python evaluate.py")]
    assert evals and "--seeds 1" in evals[0]
    assert "exactly the two steps" not in README
    assert "python evaluate.py --seeds 1" in README


def test_item19_help_on_an_env_module_works_after_import_vehgym():
    code = "import vehgym, pydoc; print(len(pydoc.render_doc(vehgym.envs.truck_rollover)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) > 5000  # the module docstring with its tables


def test_item20_zoo_eval_env_claim_and_logs_ignored():
    agents_md = (ROOT / "docs" / "agents.md").read_text()
    assert "uses the env's default scenario" not in agents_md
    assert "--eval-env-kwargs" in agents_md and "training `--env-kwargs`" in agents_md
    assert "/logs/" in (ROOT / ".gitignore").read_text().split()


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_item22_readme_snippets_run_as_written():
    blocks = _python_blocks(README)
    assert len(blocks) >= 2
    for block in blocks:
        assert "import" in block.splitlines()[0], block  # each snippet brings its imports
        exec(compile(block, "README.md", "exec"), {})


def test_item22_suite_time_is_stated_as_measured():
    line = next(ln for ln in README.splitlines() if "The test suite" in ln or "test suite:" in ln)
    assert "measured" in README[README.index(line) : README.index(line) + 400]


# ------------------------------------------------------------------ item 23: figures


class _Ep:
    def __init__(self, policy, traj):
        self.policy, self.trajectory = policy, traj


def _capture(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.figure
    import matplotlib.pyplot as plt

    figs = []
    monkeypatch.setattr(
        matplotlib.figure.Figure, "savefig", lambda self, *a, **k: figs.append(self)
    )
    monkeypatch.setattr(plt, "close", lambda *a, **k: None)
    return figs


def _truck_episode(policy, scale=1.0):
    t = np.arange(50) * 0.02
    z = np.sin(6.0 * t) * scale  # both signs: the LTR limit is drawn at ±1
    keys = ("y", "y_ref", "ltr", "yaw_rate", "yaw_rate_limit", "a_y", "delta_r",
            "brake_torque_rl", "brake_torque_rr")  # fmt: skip
    return _Ep(policy, {"t": t, **{k: z.copy() for k in keys}})


def test_item23_coinciding_policies_are_labelled_and_titles_are_readable(monkeypatch):
    import evaluate

    figs = _capture(monkeypatch)
    eps = [_truck_episode("mpc"), _truck_episode("empc"), _truck_episode("feedback", 2.0)]
    evaluate.plot_paper("TruckRollover-v0", eps, Path("unused.png"))
    fig = figs[0]
    axes = fig.axes
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert "empc (identical to mpc)" in labels and "feedback" in labels
    styles = {ln.get_label(): ln.get_linestyle() for ln in axes[0].get_lines()}
    assert styles["mpc"] != styles["empc (identical to mpc)"]
    titles = " ".join(ax.get_title() for ax in axes)
    assert "brake_torque_rl" not in titles and "rear left" in titles
    # the ±1 LTR limit is grey dash-dot, not a policy colour
    ltr_ax = next(ax for ax in axes if "load transfer" in ax.get_title())
    limit = [ln for ln in ltr_ax.get_lines() if ln.get_label() == "limit ±1"][0]
    assert limit.get_linestyle() == "-." and limit.get_color() == "0.35"


def test_item23_wheel_slip_title_and_legend_agree(monkeypatch):
    import evaluate

    figs = _capture(monkeypatch)
    t = np.arange(40) * 0.01
    keys = ("speed", "wheel_speed_linear", "slip", "slip_ref", "brake_torque", "driver_torque",
            "distance")  # fmt: skip
    ep = _Ep("pid", {"t": t, **{k: np.abs(np.sin(t)) for k in keys}})
    evaluate.plot_paper("WheelSlip-v0", [ep], Path("unused.png"))
    slip_ax = next(ax for ax in figs[0].axes if ax.get_title().startswith("slip"))
    ref = [ln.get_label() for ln in slip_ax.get_lines() if ln.get_linestyle() == "--"]
    assert ref == ["target λ_d"] and "black dashed: target λ_d" in slip_ax.get_title()
    assert "dashed: target)" not in slip_ax.get_title()
    assert "wheel_speed_linear" not in " ".join(ax.get_title() for ax in figs[0].axes)


def test_item23_fig7_explains_its_marker(monkeypatch, tmp_path):
    from vehgym.plots.truck_empc import figure7_partition

    class Law:
        def locate(self, th):
            return int(th[3] > 0)

    figs = _capture(monkeypatch)
    theta = np.zeros(8)
    figure7_partition(Law(), theta, tmp_path / "f.png", n=5, where="state at t = 2.5 s; v = 15 m/s")
    ax = figs[0].axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["+ : state at t = 2.5 s; v = 15 m/s"]
    assert "other parameters held" in ax.get_title()


@pytest.mark.parametrize("env_id", ["TruckRollover-v0"])
def test_item23_written_paths_are_real(env_id, tmp_path, capsys):
    import evaluate

    rc = evaluate.main(["--env", env_id, "--policies", "none", "--seeds", "0", "--no-plots",
                        "--quiet", "--out", str(tmp_path)])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0 and f"to: {tmp_path / env_id}" in out and "<env>" not in out
