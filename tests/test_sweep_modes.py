"""The sweep modes (eval/sweeps.py MODE_SPECS): RL2AC's ablations and the other laws on
the same robots and seeds, each (law, variant) in its own program, rows back in order (the
program cache itself: tests/test_programs.py).

CPU: 2 robots x 6 modes x 0.1 s with the untrained policy (four programs compile).
"""

import dataclasses

import jax
import numpy as np
import pytest

from envs.a1 import disturbance as D
from eval import grid_axes, policies, programs, sweeps
from rl2ac_jax import controller as C
from rl2ac_jax import dob, integral

MODES = ("baseline", "proposed", "no_composite", "ungated", "integral", "dob")


@pytest.fixture(scope="module")
def caught(request):
    """The sweeps' programs, spied on for this module: {"final": {law: last final State},
    "resets": {law: [reset State per chunk]}}."""
    seen = {"final": {}, "resets": {}}
    real = programs.compiled

    def spy(config, batch, steps, record=None):
        program = real(config, batch, steps, record)
        law = config.law

        def reset_spy(*args):
            state = program.reset(*args)
            seen["resets"].setdefault(law, []).append(state)
            return state

        def rollout_spy(policy, model, state):
            final, rec = program.rollout(policy, model, state)
            seen["final"][law] = final
            return final, rec

        return programs.Program(reset_spy, rollout_spy)

    mp = pytest.MonkeyPatch()
    mp.setattr(programs, "compiled", spy)
    request.addfinalizer(mp.undo)
    return seen


@pytest.fixture(scope="module")
def policy():
    return jax.jit(policies.untrained_policy)(jax.random.PRNGKey(0))


@pytest.fixture(scope="module")
def swept(caught, policy):
    cond = sweeps.Condition("lt", D.leg_torque("FR"), modes=MODES, settings=dict(C.PAPER_SETTINGS["leg_torque"]),
                            law_settings={"integral": {"ki": 50.0}, "dob": {"cutoff": 20.0}})
    groups = sweeps.run([cond], policy, num_robots=2, seconds=0.1, warmup=0.02, progress=False)
    resets = {law: list(states) for law, states in caught["resets"].items()}
    return cond, groups, dict(caught["final"]), resets


def test_every_mode_gets_its_rows_in_order(swept):
    cond, groups, finals, _ = swept
    assert [g.mode for g in groups] == list(MODES)
    rows = [sweeps.summary_row(g) for g in groups]
    for g, r in zip(groups, rows):
        assert r["num_robots"] == 2 and g.per_robot["mean_vx"].shape == (2,)
        assert np.all(np.isfinite(g.per_robot["mean_vx"]))
    settings = {r["mode"]: r["settings"] for r in rows}
    assert settings["baseline"] is None
    assert settings["proposed"] == cond.settings
    assert settings["no_composite"] == {**cond.settings, "kappa": 0.0}
    assert settings["integral"] == {"ki": 50.0} and settings["dob"] == {"cutoff": 20.0}
    assert set(finals) == {"rl2ac", "rl2ac_ungated", "integral", "dob"}  # one program per law


def test_each_law_ran_with_its_settings(swept):
    cond, _, finals, _ = swept
    p = finals["rl2ac"].info["ctrl_params"]  # robots: baseline x2, proposed x2, no_composite x2 (+2 pad)
    np.testing.assert_allclose(np.asarray(p.kappa)[:6], [1.2, 1.2, 1.2, 1.2, 0.0, 0.0], rtol=1e-6)
    adapt = np.asarray(finals["rl2ac"].info["adapt"])[:6]
    np.testing.assert_array_equal(adapt, [0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(np.asarray(finals["rl2ac"].info["ctrl"].k_hat)[:2], 0.0)  # baseline
    assert isinstance(finals["integral"].info["ctrl"], integral.State)
    np.testing.assert_array_equal(np.asarray(finals["integral"].info["ctrl_params"].ki), 50.0)
    assert isinstance(finals["dob"].info["ctrl"], dob.State)
    np.testing.assert_array_equal(np.asarray(finals["dob"].info["ctrl_params"].cutoff), 20.0)
    assert np.any(np.asarray(finals["dob"].info["ctrl"].tau_comp) != 0)
    for law in ("integral", "dob", "rl2ac_ungated"):  # every robot (2, and the chunk's padding) carries the disturbance
        tau = np.asarray(finals[law].info["disturbance"].joint_torque)[:, :3]
        np.testing.assert_array_equal(tau, np.broadcast_to(np.asarray(cond.disturbance.joint_torque)[:3], tau.shape))


def test_a_grid_condition_runs_its_points_and_gives_its_metrics_back_on_the_grid(swept, policy):
    """swept's disturbance and settings on a κ × λ0 grid: one group per point in the grid's order
    (κ slowest), each named by its point, knowing its place and run with its settings: its points
    (0, 3) and (1.2, 3) are swept's no_composite and proposed (the same robots and settings in the
    same program: their K̂ and tracking errors agree, to the float32 rounding a batch's other robots
    move them by, and those of κ 0 and 1.2 do not). One more axis (σ) is one more entry: the metrics
    gain its axis, at σ = 0 (the default) they are the 2-axis grid's, and the leak shrinks K̂.
    8 robots a chunk: swept's RL2AC program."""
    cond, ref, _, _ = swept
    s = cond.settings  # the paper's leg_torque setting: κ 1.2, λ0 3, k0 20
    grid = {"kappa": (0.0, s["kappa"]), "lambda0": (s["lambda0"], 1.0)}
    gc = sweeps.Condition("lt", cond.disturbance, settings=dict(s), grid=grid, modes=("proposed",))
    groups = sweeps.run([gc], policy, num_robots=2, seconds=0.1, warmup=0.02, progress=False)
    assert [g.condition.name for g in groups] == ["lt|k0.0|l3.0", "lt|k0.0|l1.0", "lt|k1.2|l3.0", "lt|k1.2|l1.0"]
    assert [g.grid_index for g in groups] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert all(g.grid_condition is gc and g.mode == "proposed" for g in groups)
    assert [sweeps.summary_row(g)["settings"] for g in groups] == [
        {**s, "kappa": k, "lambda0": lam} for k in grid["kappa"] for lam in grid["lambda0"]]
    te, axes = grid_axes.grid_metrics(groups, "lt", "proposed", "tracking_error")
    assert axes == grid and te.shape == (2, 2)
    assert [te[g.grid_index] for g in groups] == [sweeps.summary_row(g)["tracking_error"] for g in groups]
    by_mode = {g.mode: g for g in ref}

    def k_hat(g):  # [T, 12] mean over robots
        return np.asarray(g.mean_trace["k_hat"], np.float64)

    for g, mode in ((groups[0], "no_composite"), (groups[2], "proposed")):
        np.testing.assert_allclose(k_hat(g), k_hat(by_mode[mode]), rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(g.per_robot["tracking_error"], by_mode[mode].per_robot["tracking_error"], rtol=1e-5)
    gap = np.abs(k_hat(groups[0]) - k_hat(groups[2])).max()
    assert gap > 100 * np.abs(k_hat(groups[0]) - k_hat(by_mode["no_composite"])).max(), gap
    gc3 = dataclasses.replace(gc, grid={**grid, "sigma": (0.0, 1.0)})  # the one line
    groups3 = sweeps.run([gc3], policy, num_robots=2, seconds=0.1, warmup=0.02, max_batch=8, progress=False)
    te3, axes3 = grid_axes.grid_metrics(groups3, "lt", "proposed", "tracking_error")
    assert list(axes3) == ["kappa", "lambda0", "sigma"] and te3.shape == (2, 2, 2)
    assert {g.grid_index: sweeps.mode_settings(g.condition, g.mode)["sigma"] for g in groups3} == {
        (i, j, k): sigma for i in (0, 1) for j in (0, 1) for k, sigma in enumerate((0.0, 1.0))}
    np.testing.assert_allclose(te3[..., 0], te, rtol=1e-5)
    cells3, _ = grid_axes.grid_groups(groups3, "lt", "proposed")
    for (i, j), g in np.ndenumerate(grid_axes.grid_groups(groups, "lt", "proposed")[0]):
        np.testing.assert_allclose(k_hat(cells3[i, j, 0]), k_hat(g), rtol=1e-4, atol=1e-4)
        assert np.abs(k_hat(cells3[i, j, 1])).sum() < np.abs(k_hat(g)).sum()  # σ > 0 leaks K̂ toward 0


def test_unknown_mode_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"unknown mode 'pid'"):
        sweeps.rows([sweeps.Condition("x", D.none(), modes=("pid",))], 1)


def test_cli_modes_run_every_law_on_one_experiment(tmp_path, capsys):
    import json

    from eval import __main__ as cli

    argv = ["--experiment", "heavy_load", "--checkpoint", "untrained", "--num-robots", "2", "--seconds", "0.1",
            "--modes", "baseline,proposed,integral,dob", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    payload = json.loads((tmp_path / "heavy_load" / "results.json").read_text())
    rows = payload["rows"]
    assert [r["mode"] for r in rows if r["condition"] in ("nominal", "payload_19kg")] == [
        "original", "baseline", "proposed", "integral", "dob"]
    assert payload["settings"]["fall_height"] == 0.0  # the sweeps' fall rule: trunk contact or tilt
    assert all(r["num_robots"] == 2 for r in rows)
    assert list((tmp_path / "heavy_load").glob("*.png"))
    capsys.readouterr()
    assert cli.main(argv[:-4] + ["--modes", "baseline,pid", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: unknown mode 'pid'") and "\n" not in err


def test_cli_fall_height_reaches_every_program_and_bad_ones_are_one_line_errors(tmp_path, monkeypatch, capsys):
    """--fall-height 0.12 (the training env's height rule) goes to sweeps.run as an env override
    and into results.json; a negative one, or one for an experiment with its own rollouts, is a
    one-line error."""
    import json

    import dataclasses

    from eval import __main__ as cli
    from eval import runner
    from eval.registry import REGISTRY

    seen = {}

    def fake_run(conditions, policy, **kw):  # the runner's call, not a rollout
        seen.update(kw)
        return []

    monkeypatch.setattr(runner.sweeps, "run", fake_run)
    exp = dataclasses.replace(REGISTRY["heavy_load"], report=lambda groups, rows, out: [])
    args = dataclasses.make_dataclass("A", [("out", str), ("num_robots", int), ("seconds", float), ("seed", int),
                                            ("variant", str), ("fall_height", float)])(
        str(tmp_path), 2, 0.1, 0, "diagonal", 0.12)
    payload = runner.run_experiment(exp, None, "untrained", args)
    assert seen["env_overrides"] == {"fall_height": 0.12} and payload["settings"]["fall_height"] == 0.12
    assert json.loads((tmp_path / "heavy_load" / "results.json").read_text())["settings"]["fall_height"] == 0.12
    for argv, message in ((["--experiment", "heavy_load", "--fall-height", "-1"], "--fall-height must be >= 0"),
                          (["--experiment", "mechanism", "--fall-height", "0.12"], "--fall-height applies to the sweeps")):
        assert cli.main(argv + ["--checkpoint", "untrained"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"error: {message}") and "\n" not in err


def test_cli_only_keeps_the_named_conditions_and_their_grid_points(tmp_path, capsys):
    """--only payload_sweep's two payloads: exactly their rows run (nothing else, not the nominal);
    an unknown name is a one-line error that lists the names."""
    import json

    from eval import __main__ as cli

    argv = ["--experiment", "payload_sweep", "--checkpoint", "untrained", "--num-robots", "1", "--seconds", "0.1",
            "--modes", "baseline", "--only", "payload_+3kg,payload_-2kg", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    payload = json.loads((tmp_path / "payload_sweep" / "results.json").read_text())
    assert [(r["condition"], r["mode"]) for r in payload["rows"]] == [("payload_-2kg", "baseline"),
                                                                      ("payload_+3kg", "baseline")]
    assert payload["settings"]["only"] == "payload_+3kg,payload_-2kg"
    capsys.readouterr()
    assert cli.main(argv[:-4] + ["--only", "payload_+30kg", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: payload_sweep has no condition 'payload_+30kg'") and "nominal" in err
    assert "\n" not in err


# ---- paired robots: robot i of every group is the same robot -------------------------


def _start(state, i):
    """Robot i's initial base orientation and joint angles [16] and Table II factors [14]."""
    act = state.info["actuator"]
    parts = (state.pipeline_state.qpos[i, 3:19], act.kp_factor[i], act.kd_factor[i], act.motor_strength[i])
    return np.concatenate([np.atleast_1d(np.asarray(x)) for x in parts])


def test_robot_i_starts_the_same_in_every_group_and_program(swept):
    """The RL2AC program's rows: baseline 0-1, proposed 2-3, no_composite 4-5 (6-7 pad); the
    ungated, integral and dob programs hold robots 0-1 each. Robot i starts alike in all of them
    (keys once went by position in the chunk); robots 0 and 1 differ."""
    _, _, _, resets = swept
    rl2ac = resets["rl2ac"][0]
    for i in (0, 1):
        want = _start(rl2ac, i)
        for j in (2 + i, 4 + i):
            np.testing.assert_array_equal(_start(rl2ac, j), want)
        for law in ("rl2ac_ungated", "integral", "dob"):
            np.testing.assert_array_equal(_start(resets[law][0], i), want)
    assert np.abs(_start(rl2ac, 0) - _start(rl2ac, 1)).max() > 1e-3


def test_robot_i_is_the_same_across_chunks(caught, policy):
    """Two conditions in the integral program with max_batch 2: one chunk each (the swept
    fixture's compiled program), robot i starting alike in both."""
    caught["resets"].pop("integral", None)
    conds = [sweeps.Condition(name, d, modes=("integral",)) for name, d in (("a", D.none()), ("b", D.payload(2.0)))]
    sweeps.run(conds, policy, num_robots=2, seconds=0.1, warmup=0.02, max_batch=2, progress=False)
    first, second = caught["resets"]["integral"]  # one reset per chunk
    for i in (0, 1):
        np.testing.assert_array_equal(_start(second, i), _start(first, i))
    assert np.abs(_start(first, 0) - _start(first, 1)).max() > 1e-3


@pytest.mark.parametrize("B, max_batch, devices, want", [
    (14, 8192, 1, 16),        # small: a power of two, as before
    (4, 2, 1, 2),             # the chunk test above: two chunks of 2
    (768, 8192, 1, 768),      # one chunk, a multiple of 256 (the old rule padded it to 1024)
    (10496, 8192, 1, 5376),   # payload_sweep at 256 robots: 2 x 5376, not 2 x 8192
    (10496, 8192, 8, 5376),   # already a multiple of 8 devices
    (300, 8192, 3, 513),      # 512 rounded up so 3 devices split it evenly
    (9000, 8000, 1, 4608),    # never above max_batch before the device rounding
])
def test_chunk_size_covers_every_robot_with_little_padding(B, max_batch, devices, want):
    chunk = sweeps.chunk_size(B, max_batch, devices)
    assert chunk == want
    n = -(-B // chunk)
    assert n == -(-B // max_batch) and chunk % devices == 0
    assert n * chunk - B < n * (sweeps.CHUNK_QUANTUM + devices)  # under one quantum of padding per chunk


def test_chunk_size_rejects_empty_batches():
    with pytest.raises(ValueError, match="both must be >= 1"):
        sweeps.chunk_size(0, 8192)


def test_two_modes_with_identical_settings_give_identical_robots(policy):
    """Original and baseline under no disturbance are the same experiment twice (PD, adapt 0):
    robot i of one is robot i of the other, trajectory for trajectory. 4 robots x 2 modes fill
    the RL2AC program of the swept fixture (8 robots, 5 steps): no new compile."""
    cond = sweeps.Condition("none", D.none(), modes=("original", "baseline"))
    original, baseline = sweeps.run([cond], policy, num_robots=4, seconds=0.1, warmup=0.02, progress=False)
    np.testing.assert_array_equal(original.path, baseline.path)  # [T, 4, 2] per robot
    for name, x in original.per_robot.items():
        np.testing.assert_array_equal(x, baseline.per_robot[name], err_msg=name)
    for name, x in original.sample.items():
        np.testing.assert_array_equal(x, baseline.sample[name], err_msg=name)
    assert np.abs(original.path[-1, 0] - original.path[-1, 1]).max() > 1e-4  # the robots differ


def test_cli_rl2ac_settings_replace_the_papers_in_every_proposed_row(tmp_path, capsys):
    """--rl2ac-settings: every RL2AC row runs (and records) the given settings instead of the
    experiment's (the fast start's Γ0 too); bad entries and gridded experiments are one-line errors."""
    import json

    from eval import __main__ as cli

    argv = ["--experiment", "heavy_load", "--checkpoint", "untrained", "--num-robots", "1", "--seconds", "0.1",
            "--modes", "baseline,proposed,no_composite", "--rl2ac-settings", "kappa=4.5, k0=5", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    payload = json.loads((tmp_path / "heavy_load" / "results.json").read_text())
    by = {(r["condition"], r["mode"]): r["settings"] for r in payload["rows"]}
    assert by["payload_19kg", "proposed"] == by["payload_19kg_fast_start", "proposed"] == {"kappa": 4.5, "k0": 5.0}
    assert by["payload_19kg", "no_composite"] == {"kappa": 0.0, "k0": 5.0}  # the mode's override wins
    assert by["payload_19kg", "baseline"] is None
    assert payload["settings"]["rl2ac_settings"] == "kappa=4.5,k0=5"
    assert "kappa=4.5,k0=5" in (tmp_path / "heavy_load" / "table.md").read_text()
    for bad, words in ((["--rl2ac-settings", "kapa=1"], "write NAME=VALUE"),
                       (["--rl2ac-settings", "k0=0"], "k0, gamma0 and k_hat_max > 0"),
                       (["--rl2ac-settings", "k_hat_max=0"], "k0, gamma0 and k_hat_max > 0"),
                       (["--rl2ac-settings", "kappa=x"], "is not a number"),
                       (["--experiment", "gain_sweep", "--rl2ac-settings", "kappa=1"], "chooses its own")):
        capsys.readouterr()
        assert cli.main(["--checkpoint", "untrained", "--experiment", "heavy_load", "--out", str(tmp_path)] + bad) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and words in err and "\n" not in err, err


def test_terrains_summary_compares_only_the_terrains_that_ran_both_modes(tmp_path):
    """Fig. 22's summary line from rows alone: the paper's two figures from baseline and proposed,
    a plain sentence (no KeyError, which once lost a 16-minute run) when --modes drops the baseline."""
    from eval import experiments as E

    def row(t, mode, vx, err):
        return dict(condition=t, mode=mode, value=float(E.FIG22_ORDER.index(t)), num_robots=4, mean_vx=vx,
                    vx_ci95=[vx - 0.01, vx + 0.01], fall_rate=0.0, tracking_error=err)

    rows = [row(t, m, vx, err) for t in E.FIG22_ORDER
            for m, vx, err in (("baseline", 0.40 if t == "plane" else 0.30, 0.2), ("proposed", 0.45, 0.1))]
    line = E._report_terrains([], rows, tmp_path)[1]
    assert "mean over the six terrains: 50.0%" in line  # (0.2 - 0.1) / 0.2 on every terrain
    assert "baseline 25.0%, RL2AC 0.0%" in line  # (0.40 - 0.30) / 0.40; proposed does not drop
    line = E._report_terrains([], [r for r in rows if r["mode"] == "proposed"], tmp_path)[1]
    assert "needs the baseline and proposed" in line
    some = [r for r in rows if r["condition"] in ("lawn", "sand")]
    assert "mean over lawn, sand: 50.0%" in E._report_terrains([], some, tmp_path)[1]
    assert (tmp_path / "terrains.png").exists() and (tmp_path / "terrains.csv").exists()


def test_keep_modes_runs_one_laws_grid_and_bad_choices_are_one_line_errors(capsys):
    """--keep-modes integral_now on compensators: its default and its own Ki x tau grid per
    condition, nothing of the other laws; an unknown mode or one the experiment never runs is a
    one-line error."""
    from eval import __main__ as cli
    from eval import experiments

    def points(conds):  # a grid condition's points (eval/grid_axes.py)
        return [p for c in conds for p, _ in grid_axes.points(c)]

    kept = points(experiments.keep_modes(experiments.compensators(), ["integral_now"]))
    assert {m for c in kept for m in c.modes} == {"integral_now"}
    grid = len(experiments.GRID_KI) * len(experiments.GRID_TAU_I) * len(experiments.GRID_SWING_LEAK["integral_now"])
    assert len(kept) == (grid + 1) * (1 + len(experiments.COMPENSATOR_DISTURBANCES))
    assert all(c.law_settings.get("integral_now") for c in kept if "|" in c.name)
    both = points(experiments.keep_modes(experiments.compensators(), ["baseline", "integral_now"]))
    assert [c.modes for c in both if "|" not in c.name][0] == ("baseline", "integral_now")
    for argv, want in ((["--keep-modes", "pid"], "error: --keep-modes: unknown mode 'pid'"),
                       (["--keep-modes", "dob_now"], "error: --keep-modes 'dob_now': heavy_load runs none of them")):
        capsys.readouterr()
        assert cli.main(["--experiment", "heavy_load", "--checkpoint", "untrained"] + argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(want) and "\n" not in err, err
