"""The training-scale study (eval/scale.py) and stacked policies (rl2ac_jax.policy.stack)."""

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import eval.__main__ as cli
from eval import policies, scale
from rl2ac_jax import policy as policy_lib

ROOT = pathlib.Path(__file__).resolve().parent.parent
FLAT = ROOT / "checkpoints" / "rl2ac_a1_cpu12m"
SNAP_25M = ROOT / "checkpoints" / "scale" / "0025067520"  # the paper-scale run at 25.1M env steps


def _obs(batch: int, key) -> dict:
    k1, k2 = jax.random.split(key)
    return {"state": jax.random.normal(k1, (batch, 45)), "history": jax.random.normal(k2, (batch, 225)),
            "velocity": jnp.zeros((batch, 3))}


def test_a_stacked_policy_runs_policy_p_on_block_p():
    a, b = policies.untrained_policy(jax.random.PRNGKey(0)), policies.untrained_policy(jax.random.PRNGKey(1))
    stacked = policy_lib.stack([a, b])
    assert policy_lib.num_stacked(stacked) == 2 and policy_lib.num_stacked(a) == 0
    obs = _obs(6, jax.random.PRNGKey(2))
    out = jax.jit(policy_lib.act)(stacked, obs)
    first = jax.tree.map(lambda x: x[:3], obs)
    second = jax.tree.map(lambda x: x[3:], obs)
    np.testing.assert_allclose(out.action[:3], policy_lib.act(a, first).action, atol=1e-5)
    np.testing.assert_allclose(out.action[3:], policy_lib.act(b, second).action, atol=1e-5)
    np.testing.assert_allclose(out.q_ref[3:], policy_lib.act(b, second).q_ref, atol=1e-5)
    assert not np.allclose(out.action[3:], policy_lib.act(a, second).action, atol=1e-3)


def test_stacking_policies_of_other_networks_is_refused():
    a = policies.untrained_policy(jax.random.PRNGKey(0))
    other = a.replace(actor_params=jax.tree.map(lambda x: x[..., :1] if x.ndim else x, a.actor_params))
    with pytest.raises(ValueError, match="other networks"):
        policy_lib.stack([a, other])
    with pytest.raises(ValueError, match="no policies"):
        policy_lib.stack([])


def test_missing_or_empty_snapshot_folders_are_one_line_errors(tmp_path, capsys):
    assert cli.main(["--experiment", "scale", "--checkpoints", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "not a folder of snapshots" in capsys.readouterr().err
    (tmp_path / "empty" / "x").mkdir(parents=True)
    assert cli.main(["--experiment", "scale", "--checkpoints", str(tmp_path / "empty"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds no policy folder" in err and len(err.strip().splitlines()) == 1


def test_scale_runs_every_snapshot_in_one_program_paired_and_ordered(tmp_path):
    """Two shipped policies as snapshots (12.3M and 25.1M env steps), linked in reverse name order:
    rows come back ordered by env steps, one per (snapshot, condition, mode), with the paired
    difference; and the stacked run gives snapshot A the same numbers as a run that stacks A twice
    (each block runs its own policy on the same robots)."""
    snaps = tmp_path / "snaps"
    snaps.mkdir()
    (snaps / "a").symlink_to(SNAP_25M)
    (snaps / "b").symlink_to(FLAT)
    found = scale.find_snapshots(snaps)
    assert [s.path.name for s in found] == ["b", "a"]  # by env steps, not by name
    assert found[0].env_steps < found[1].env_steps

    out = tmp_path / "out"
    argv = ["--experiment", "scale", "--checkpoints", str(snaps), "--num-robots", "2", "--seconds", "0.1",
            "--conditions", "heavy_load,leg_torque", "--out", str(out)]
    assert cli.main(argv) == 0
    payload = json.loads((out / "scale" / "results.json").read_text())
    rows, pairs = payload["rows"], payload["paired"]
    names = ["heavy_load/payload_19kg", "leg_torque/rf_torque"]
    assert [(r["env_steps"], r["condition"], r["mode"]) for r in rows] == [
        (s.env_steps, n, m) for s in found for n in names for m in ("baseline", "proposed")]
    assert all(r["num_robots"] == 2 and np.isfinite(r["mean_vx"]) for r in rows)
    assert [(p["env_steps"], p["condition"]) for p in pairs] == [(s.env_steps, n) for s in found for n in names]
    by = {(r["env_steps"], r["condition"], r["mode"]): r for r in rows}
    for p in pairs:
        d = by[(p["env_steps"], p["condition"], "proposed")]["mean_vx"] - by[(p["env_steps"], p["condition"], "baseline")]["mean_vx"]
        assert p["d_mean_vx"] == pytest.approx(d, abs=1e-9)
        assert p["d_mean_vx_ci95"][0] <= p["d_mean_vx"] <= p["d_mean_vx_ci95"][1]
    for f in ("scale.csv", "table.md", "scale.png"):
        assert (out / "scale" / f).stat().st_size > 0
    assert payload["settings"]["device"]["platform"] == "cpu"
    assert payload["settings"]["fall_height"] == 0.0  # the evaluation's rule: trunk contact or tilt

    # Each block runs its own policy: stacking one snapshot twice reproduces the mixed run's rows
    # of that snapshot in its own block (same program, same robots, same batch positions; a robot
    # in another position of the batch differs by float rounding, which contact can amplify).
    conds = [c for c in scale.conditions() if c.name in names]
    for p, snap in enumerate(found):
        policy = policy_lib.load_policy(snap.path)
        groups = scale.rollouts(conds, [policy, policy], num_robots=2, seconds=0.1, warmup=0.025)[p]
        for g in groups:
            mixed = by[(snap.env_steps, g.condition.name, g.mode)]
            assert float(np.mean(g.per_robot["mean_vx"])) == pytest.approx(mixed["mean_vx"], abs=1e-6)
    other = [by[(found[1].env_steps, n, m)]["mean_vx"] for n in names for m in ("baseline", "proposed")]
    mine = [by[(found[0].env_steps, n, m)]["mean_vx"] for n in names for m in ("baseline", "proposed")]
    assert not np.allclose(other, mine, atol=1e-4)  # the snapshots' policies differ
