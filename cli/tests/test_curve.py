"""`cerebra curve`: every numbered checkpoint of a lerobot-train run is scored on the same seeds, in step order."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from cerebra.cli import curve
from cerebra.cli.main import main


def make_run(tmp_path: Path, steps: list[int]) -> Path:
    run = tmp_path / "act_run"
    for s in steps:
        model = run / "checkpoints" / f"{s:06d}" / "pretrained_model"
        model.mkdir(parents=True)
        (model / "config.json").write_text("{}")
    (run / "checkpoints" / "last").symlink_to(run / "checkpoints" / f"{steps[-1]:06d}")
    (run / "checkpoints" / "000050").mkdir()   # an interrupted save: no policy in it
    return run


def args(run: Path, **kw: Any) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    curve.add_parser(p)
    ns = p.parse_args([str(run), *[f"--{k.replace('_', '-')}={v}" for k, v in kw.items()]])
    return ns


def test_checkpoints_are_the_numbered_ones_with_a_policy_in_step_order(tmp_path):
    run = make_run(tmp_path, [1000, 500, 1500])
    assert [s for s, _ in curve.checkpoints(run)] == [500, 1000, 1500]


def test_each_checkpoint_is_served_as_the_lerobot_brain_on_the_same_seeds_and_the_curve_is_plotted(tmp_path):
    run = make_run(tmp_path, [500, 1000])
    seen: list[list[str]] = []

    def evaluate(cmd: list[str]) -> dict[str, Any]:
        seen.append(cmd)
        step = 500 if "000500" in " ".join(cmd) else 1000
        return {"episodes": 4, "success_rate": step / 2000, "spl": step / 4000}

    ns = args(run, scenario="stage2", episodes=4, seed=7, eval_arg="--time-limit=30")
    points = curve.learning_curve(curve.checkpoints(run), ns, evaluate)
    assert [(p.step, p.success_rate, p.spl) for p in points] == [(500, 0.25, 0.125), (1000, 0.5, 0.25)]
    for cmd in seen:
        assert cmd[1:9] == ["eval", "--backend", "lerobot", "--scenario", "stage2", "--episodes", "4", "--seed"]
        assert "7" in cmd and "--time-limit=30" in cmd
    assert seen[0][seen[0].index("--env") + 1] == f"LEROBOT_POLICY_PATH={run}/checkpoints/000500/pretrained_model"
    out = tmp_path / "curve.png"
    curve.plot(points, str(out), "t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_summary_without_json_is_a_clear_error(tmp_path):
    try:
        curve.run_eval(["/bin/echo", "no summary here"])
    except RuntimeError as e:
        assert "without a JSON summary" in str(e)
    else:
        raise AssertionError("no error")
    assert curve.run_eval(["/bin/echo", json.dumps({"episodes": 1, "success_rate": 1.0})])["episodes"] == 1


def test_usage_errors_exit_2_naming_the_problem(tmp_path, capsys):
    assert main(["curve", str(tmp_path / "nowhere")]) == 2
    assert "no checkpoints/ folder" in capsys.readouterr().err
    run = make_run(tmp_path, [500])
    assert main(["curve", str(run), "--steps", "9999"]) == 2
    assert "no checkpoints to evaluate" in capsys.readouterr().err
    assert main(["curve", str(run), "--steps", "five"]) == 2
    assert "not a list of integers" in capsys.readouterr().err


def test_resume_scores_only_new_checkpoints_and_names_the_best(tmp_path, monkeypatch, capsys):
    # A curve that follows a run still training: the second call scores only the checkpoint saved since.
    run = make_run(tmp_path, [500, 1000])
    scored: list[str] = []
    rates = {"000500": 0.5, "001000": 0.9, "001500": 0.9}

    def evaluate(cmd: list[str]) -> dict[str, Any]:
        ckpt = next(k for k in rates if k in " ".join(cmd))
        scored.append(ckpt)
        return {"episodes": 10, "success_rate": rates[ckpt], "spl": 0.5}

    monkeypatch.setattr(curve, "run_eval", evaluate)
    path = tmp_path / "val.json"
    base = ["curve", str(run), "--episodes", "10", "--seed", "500", "--json", str(path), "--resume"]
    assert main(base) == 0 and scored == ["000500", "001000"]
    model = run / "checkpoints" / "001500" / "pretrained_model"
    model.mkdir(parents=True)
    (model / "config.json").write_text("{}")
    capsys.readouterr()
    assert main(base) == 0 and scored == ["000500", "001000", "001500"]
    out = json.loads(path.read_text())
    assert [p["step"] for p in out["points"]] == [500, 1000, 1500]
    assert out["best_step"] == 1000   # ties go to the earlier checkpoint
    # another seed would mix two curves in one file: refused, naming the difference
    assert main([*base[:5], "7", *base[6:]]) == 2
    assert "'seed': 500" in capsys.readouterr().err
    assert main(["curve", str(run), "--resume"]) == 2
    assert "--resume needs --json" in capsys.readouterr().err
