"""benchmarks.time_to_walk_report: the first in-training check that meets the nominal
criteria, with seconds from metrics.jsonl's elapsed_s or from the TensorBoard events."""

import datetime
import json

import pytest
from tensorboardX import SummaryWriter

from benchmarks import time_to_walk_report as R


def _walk(vx05, vx02, yaw, fall=0.0):
    return {"walk/vx05/vx": vx05, "walk/vx05/vy": 0.0, "walk/vx05/yaw_rate": 0.0, "walk/vx05/fall": fall,
            "walk/vx02/vx": vx02, "walk/vx02/vy": 0.0, "walk/vx02/yaw_rate": 0.0, "walk/vx02/fall": 0.0,
            "walk/yaw05/vx": 0.0, "walk/yaw05/vy": 0.0, "walk/yaw05/yaw_rate": yaw, "walk/yaw05/fall": 0.0}


ROWS = [  # (iteration, env steps, walk): fails on vx02, on falls, passes, passes
    (10, 1000, _walk(0.50, 0.10, 0.50)),
    (20, 2000, _walk(0.50, 0.20, 0.50, fall=0.03)),
    (30, 3000, _walk(0.46, 0.24, 0.41)),
    (40, 4000, _walk(0.50, 0.20, 0.50)),
]


def _run(tmp_path, elapsed: bool):
    run = tmp_path / "run"
    run.mkdir()
    with (run / "metrics.jsonl").open("w") as f:
        f.write(json.dumps({"env_steps": 500, "iteration": 5, "episode/reward": 0.1}) + "\n")  # no walk check
        for it, steps, walk in ROWS:
            f.write(json.dumps({"env_steps": steps, "iteration": it, **({"elapsed_s": it * 2.0} if elapsed else {}),
                                **walk}) + "\n")
    return run


def test_first_pass_from_elapsed_s(tmp_path):
    out = R.report(_run(tmp_path, elapsed=True))
    assert [c["passes"] for c in out["checks"]] == [False, False, True, True]
    assert out["first_pass"]["iteration"] == 30 and out["first_pass"]["elapsed_s"] == 60.0


def test_first_pass_from_events_and_commands_log(tmp_path):
    run = _run(tmp_path, elapsed=False)
    t0 = datetime.datetime(2026, 12, 21, 18, 0, 0, tzinfo=datetime.timezone.utc)
    (run / "commands.log").write_text(f"{t0.isoformat(timespec='seconds')} python -m train --output-dir run\n")
    with SummaryWriter(str(run / "tensorboard")) as w:
        for it, steps, walk in ROWS[:3]:  # the last check's event never flushed (a killed run)
            w.add_scalar("walk/vx05/vx", walk["walk/vx05/vx"], steps, walltime=t0.timestamp() + 7.0 * it)
    out = R.report(run)
    assert [c["elapsed_s"] for c in out["checks"]] == [70.0, 140.0, 210.0, None]
    assert out["first_pass"]["iteration"] == 30 and out["first_pass"]["elapsed_s"] == 210.0


def test_bad_run_folders(tmp_path):
    with pytest.raises(SystemExit, match="not found"):
        R.report(tmp_path)
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"env_steps": 1, "iteration": 1}) + "\n")
    with pytest.raises(SystemExit, match="--eval-interval"):
        R.report(tmp_path)
