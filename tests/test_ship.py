"""train.ship: a run folder -> checkpoints/rl2ac_a1 with policy.json, config and learning curve."""

import dataclasses
import json

import jax
import numpy as np
import pytest
from fake_env import Q_DEFAULT, FakeA1Env

from rl2ac_jax import policy as rl2ac_policy
from train import __main__ as train_main
from train import checkpoint, loop, ship
from train.config import PPOConfig, TrainConfig

WALKING = {"vx05": {"vx": 0.48, "fall_rate": 0.0}, "vx02": {"vx": 0.21, "fall_rate": 0.0},
           "yaw05": {"yaw_rate": 0.46, "fall_rate": 0.0}, "vx05_randomized": {"vx": 0.44, "fall_rate": 0.03}}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A `python -m train`-shaped folder: checkpoint 7, config.json, metrics.jsonl, commands.log."""
    trainer = loop.make_trainer(
        TrainConfig(num_envs=4, ppo=PPOConfig(unroll_length=4, num_minibatches=2)), FakeA1Env())
    out = tmp_path_factory.mktemp("run")
    meta = checkpoint.make_meta(trainer, 7, 112, 12.5, q_default=np.asarray(Q_DEFAULT).tolist())
    checkpoint.save(out, 7, loop.fresh_start(trainer).state, meta)
    (out / "config.json").write_text(json.dumps({"seed": 0}))
    rows = [{"iteration": i, "env_steps": 16 * i, "episode/reward": 0.1 * i, "walk/vx05/vx": 0.05 * i}
            for i in range(1, 8)]
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    train_main._log_command(str(out), ["--output-dir", str(out), "--time-limit-s", "470"])
    train_main._log_command(str(out), ["--output-dir", str(out), "--resume"])
    return out


def _walk_json(tmp_path, results):
    path = tmp_path / "walk.json"
    path.write_text(json.dumps({"benchmark": "walk", "device": {"device_kind": "H100"}, "results": results}))
    return str(path)


def test_ship_writes_a_loadable_policy_and_its_record(run_dir, tmp_path):
    out = tmp_path / "rl2ac_a1"
    ship.ship(ship.Args(run_dir=str(run_dir), out=str(out), walk_json=_walk_json(tmp_path, WALKING)))
    assert (out / "checkpoints" / "7").is_dir() and (out / "learning_curve.png").stat().st_size > 1000
    assert json.loads((out / "config.json").read_text()) == {"seed": 0}
    record = json.loads((out / "policy.json").read_text())
    assert record["iteration"] == 7 and record["env_steps"] == 112 and record["wall_time_s"] == 12.5
    assert [c.split(" ", 1)[1] for c in record["commands"]] == [
        f"python -m train --output-dir {run_dir} --time-limit-s 470",
        f"python -m train --output-dir {run_dir} --resume"]
    assert record["walks"] and len(record["criteria"]) == len(ship.CRITERIA)
    shipped, source = rl2ac_policy.load_policy(out), rl2ac_policy.load_policy(run_dir)
    obs = jax.vmap(FakeA1Env().reset)(jax.random.split(jax.random.PRNGKey(0), 2)).obs
    np.testing.assert_array_equal(rl2ac_policy.act(shipped, obs).action, rl2ac_policy.act(source, obs).action)


def test_each_criterion_can_fail():
    assert all(c["pass"] for c in ship.check_criteria(WALKING).values())
    for cond, key, value in [("vx05", "vx", 0.40), ("vx05", "fall_rate", 0.05), ("vx02", "vx", 0.26),
                             ("yaw05", "yaw_rate", 0.38), ("vx05_randomized", "fall_rate", 0.08)]:
        results = json.loads(json.dumps(WALKING))
        results[cond][key] = value
        failed = [n for n, c in ship.check_criteria(results).items() if not c["pass"]]
        assert len(failed) == 1, (cond, key, failed)


def test_an_existing_out_needs_force_and_is_replaced_whole(run_dir, tmp_path):
    out = tmp_path / "rl2ac_a1"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    args = ship.Args(run_dir=str(run_dir), out=str(out), walk_json=_walk_json(tmp_path, WALKING))
    with pytest.raises(SystemExit, match="exists; pass --force"):
        ship.ship(args)
    assert (out / "stale.txt").exists()  # nothing lost
    ship.ship(dataclasses.replace(args, force=True))
    assert not (out / "stale.txt").exists() and (out / "policy.json").exists()
    assert not any(p.name.endswith((".tmp-ship", ".old-ship")) for p in tmp_path.iterdir())


def test_bad_input_is_a_one_line_error(run_dir, tmp_path, capsys):
    bad = tmp_path / "walk.json"
    bad.write_text("{not json")
    with pytest.raises(SystemExit, match="is not an eval.walk output"):
        ship.ship(ship.Args(run_dir=str(run_dir), out=str(tmp_path / "o"), walk_json=str(bad)))
    assert not (tmp_path / "o").exists()
    assert ship.main([str(tmp_path / "no_run"), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: no checkpoint") and "\n" not in err


def test_a_partial_walk_eval_does_not_ship_as_walking(run_dir, tmp_path):
    """Only vx05 measured: two criteria pass, three are missing, so `walks` is false."""
    out = tmp_path / "rl2ac_a1"
    ship.ship(ship.Args(run_dir=str(run_dir), out=str(out), walk_json=_walk_json(tmp_path, {"vx05": WALKING["vx05"]})))
    record = json.loads((out / "policy.json").read_text())
    assert len(record["criteria"]) == 2 and all(c["pass"] for c in record["criteria"].values())
    assert len(record["criteria_missing"]) == 3 and record["walks"] is False
    # the default --physics legged_gym: 5 ms x 4 (train/config.py TRAIN_PHYSICS)
    assert "200 Hz" in record["what"] and "4 x 5 ms" in record["what"] and "terrain flat" in record["what"]


def test_describe_reads_the_physics_preset_and_env_kwargs():
    assert "1000 Hz (20 x 1 ms" in ship.describe({"physics": "env"})
    assert "1000 Hz (20 x 1 ms" in ship.describe({})  # a config from before the preset existed
    assert "400 Hz (8 x 2.5 ms" in ship.describe({"env_kwargs": {"sim_dt": 0.0025, "n_substeps": 8}})
    assert "200 Hz (4 x 5 ms" in ship.describe({"physics": "legged_gym"})
    # a run recorded with EnvConfig's groups: its env_config names the physics and the ground
    nested = {"physics": "legged_gym", "env_config": {"sim": {"dt": 0.01, "n_substeps": 2, "solver_iterations": 7},
                                                       "terrain": {"kind": "mixed_stairs"}}}
    text = ship.describe(nested)
    assert "100 Hz (2 x 10 ms" in text and "7 Newton iterations" in text and "terrain mixed_stairs" in text
    # a checkpoint's meta holds the TrainConfig record: its env group has the --env.sim.* flags
    record = {"physics": "legged_gym", "terrain": "mixed_stairs", "env_kwargs": {},
              "env": {"sim": {"dt": 0.005, "n_substeps": 4, "solver_iterations": 10}, "terrain": {"kind": "flat"}}}
    text = ship.describe(record)
    assert "200 Hz (4 x 5 ms" in text and "10 Newton iterations" in text and "terrain mixed_stairs" in text
    assert "1000 Hz (20 x 1 ms" in ship.describe(dict(record, physics="env"))


def test_a_truncated_metrics_line_costs_the_curve_only(run_dir, tmp_path, capsys):
    """A run killed mid-write leaves half a JSON line: the policy still ships, with a warning."""
    import shutil

    broken = tmp_path / "run"
    shutil.copytree(run_dir, broken)
    with open(broken / "metrics.jsonl", "a") as f:
        f.write('{"iteration": 8, "env_st')
    out = tmp_path / "rl2ac_a1"
    ship.ship(ship.Args(run_dir=str(broken), out=str(out), walk_json=_walk_json(tmp_path, WALKING)))
    assert (out / "policy.json").exists() and not (out / "learning_curve.png").exists()
    assert "warning: no learning curve" in capsys.readouterr().err


def test_a_terrain_walk_json_goes_into_the_record(run_dir, tmp_path):
    path = tmp_path / "terrain.json"
    path.write_text(json.dumps({"benchmark": "terrain_walk", "results": {"stairs_up": {"reached_top": 0.9}},
                                "checks": {"stairs_up reached_top >= 0.8": True}}))
    out = tmp_path / "rl2ac_a1_rough"
    ship.ship(ship.Args(run_dir=str(run_dir), out=str(out), walk_json=_walk_json(tmp_path, WALKING),
                        terrain_json=(str(path),)))
    record = json.loads((out / "policy.json").read_text())
    assert record["terrain_checks"] == {"stairs_up reached_top >= 0.8": True}
    assert record["terrain_checks_missing"] == ["rough", "flat"]
    assert record["terrain_walk"]["results"]["stairs_up"]["reached_top"] == 0.9
    # a walk JSON passed as the terrain one is refused on one line, and nothing is written
    with pytest.raises(SystemExit, match="--terrain-json .* is not an eval.terrain_walk output"):
        ship.ship(ship.Args(run_dir=str(run_dir), out=str(tmp_path / "o"), walk_json=_walk_json(tmp_path, WALKING),
                            terrain_json=(_walk_json(tmp_path, WALKING),)))
    assert not (tmp_path / "o").exists()


def _terrain_json(tmp_path, name, results, checks, checkpoint="runs/r"):
    path = tmp_path / name
    path.write_text(json.dumps({"benchmark": "terrain_walk", "args": {"checkpoint": checkpoint, "num_robots": 256},
                                "results": results, "checks": checks}))
    return str(path)


def test_terrain_jsons_run_apart_are_merged(run_dir, tmp_path):
    """The CPU runs the stairs and rough/flat apart: ship merges them, and refuses a mismatch."""
    stairs = _terrain_json(tmp_path, "s.json", {"stairs_up": {"reached_top": 0.9}},
                           {"stairs_up reached_top >= 0.8": True})
    rest = _terrain_json(tmp_path, "r.json", {"rough": {"fall_rate": 0.0}, "flat": {"mean_vx": 0.44}},
                         {"rough fall_rate <= 0.05": True, "flat mean_vx >= 0.45": False})
    out = tmp_path / "rl2ac_a1_rough"
    ship.ship(ship.Args(run_dir=str(run_dir), out=str(out), walk_json=_walk_json(tmp_path, WALKING),
                        terrain_json=(stairs, rest)))
    record = json.loads((out / "policy.json").read_text())
    assert record["terrain_checks"] == {"stairs_up reached_top >= 0.8": True, "rough fall_rate <= 0.05": True,
                                        "flat mean_vx >= 0.45": False}
    assert record["terrain_checks_missing"] == [] and record["terrain_walk"]["merged_from"] == [stairs, rest]
    assert set(record["terrain_walk"]["results"]) == {"stairs_up", "rough", "flat"}
    other = _terrain_json(tmp_path, "o.json", {"flat": {"mean_vx": 0.5}}, {}, checkpoint="runs/other")
    with pytest.raises(SystemExit, match="has checkpoint 'runs/other'"):
        ship.ship(ship.Args(run_dir=str(run_dir), out=str(tmp_path / "o"), walk_json=_walk_json(tmp_path, WALKING),
                            terrain_json=(stairs, other)))
    with pytest.raises(SystemExit, match="repeats flat"):
        ship.ship(ship.Args(run_dir=str(run_dir), out=str(tmp_path / "o"), walk_json=_walk_json(tmp_path, WALKING),
                            terrain_json=(rest, _terrain_json(tmp_path, "f.json", {"flat": {"mean_vx": 0.5}}, {}))))
    assert not (tmp_path / "o").exists()


def test_walk_jsons_from_two_machines_merge_and_disagreeing_ones_are_refused(run_dir, tmp_path):
    """--walk-json a.json b.json: the nominal commands from one machine and the randomized one
    from another go into one record with every criterion checked; outputs at different robot
    counts, or repeating a condition, are a one-line error."""
    nominal = {k: v for k, v in WALKING.items() if k != "vx05_randomized"}
    def walk_json(name, results, num_robots=256):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"benchmark": "walk", "device": {"device_kind": name}, "results": results,
                                    "args": {"num_robots": num_robots, "seconds": 10.0, "seed": 0}}))
        return str(path)

    a = walk_json("a", nominal)
    b = walk_json("b", {"vx05_randomized": WALKING["vx05_randomized"]})
    out = tmp_path / "merged"
    ship.ship(ship.Args(run_dir=str(run_dir), out=str(out), walk_json=(a, b)))
    record = json.loads((out / "policy.json").read_text())
    assert set(record["walk"]["results"]) == set(WALKING)
    assert record["walk"]["merged_from"] == [a, b] and not record["criteria_missing"] and record["walks"]
    with pytest.raises(SystemExit, match="repeats vx02, vx05, yaw05"):
        ship.ship(ship.Args(run_dir=str(run_dir), out=str(tmp_path / "o"), walk_json=(a, a)))
    c = walk_json("c", {"vx05_randomized": WALKING["vx05_randomized"]}, num_robots=8)
    with pytest.raises(SystemExit, match="num_robots 8"):
        ship.ship(ship.Args(run_dir=str(run_dir), out=str(tmp_path / "o"), walk_json=(a, c)))
