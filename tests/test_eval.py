"""Tests of eval/: every named sweep runs (2 robots x 0.2 s) and writes well-formed outputs;
metrics against hand-computed values; bad CLI input gives a one-line error."""

import csv
import json

import numpy as np
import pytest

from eval import __main__ as cli
from eval import experiments, grid_axes, io, metrics, sweeps
from made_up_groups import made_up_groups

# compensators: ~190 groups, minutes on 2 CPU cores; its report is tested on synthetic rows below
SWEEPS = [n for n, e in experiments.REGISTRY.items() if e.run is None and n != "compensators"]


PER_ROBOT_VX: dict = {}  # experiment -> [per-robot mean v_x of each results row], caught on the way


@pytest.fixture(scope="module")
def all_outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    real_run, real_row = experiments.run_experiment, sweeps.summary_row
    current = []

    def run_spy(exp, *args, **kwargs):
        current[:] = [exp.name]
        return real_run(exp, *args, **kwargs)

    def row_spy(group):
        PER_ROBOT_VX.setdefault(current[0], []).append(np.asarray(group.per_robot["mean_vx"], np.float64))
        return real_row(group)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(experiments, "run_experiment", run_spy)
        mp.setattr(sweeps, "summary_row", row_spy)
        # plant: a custom runner in the same list (the mechanism's own run: tests/test_mechanism.py).
        # 2 policy steps (the runner's warmup, a quarter of the run, rounds to none): 605 + 196 grid
        # groups are most of this run's time, in simulation, and no other file runs these programs
        rc = cli.main(["--experiment", ",".join(SWEEPS + ["plant"]), "--checkpoint", "untrained",
                       "--num-robots", "2", "--seconds", "0.04", "--max-batch", "32", "--out", str(out)])
    assert rc == 0
    return out


@pytest.mark.parametrize("name", SWEEPS)
def test_each_sweep_writes_well_formed_outputs(all_outputs, name):
    d = all_outputs / name
    res = json.loads((d / "results.json").read_text())
    assert res["experiment"] == name and isinstance(res["settings"], dict)
    # the card is named in the JSON and in table.md (a GPU run's numbers are told apart from a CPU run's)
    dev = res["settings"]["device"]
    assert dev["platform"] == "cpu" and dev["jax"] and dev["device_count"] >= 1
    assert f"on {io.device_label(dev)}." in (d / "table.md").read_text()
    assert res["rows"], "no rows"
    assert len(PER_ROBOT_VX[name]) == len(res["rows"])
    for r, vx in zip(res["rows"], PER_ROBOT_VX[name]):
        assert r["mode"] in sweeps.MODES
        assert r["num_robots"] == 2 and vx.shape == (2,)
        # the 95% Student-t interval of the mean of 2 robots, by hand: t(0.975, 1) = 12.706
        mean, half = vx.mean(), 12.706 * vx.std(ddof=1) / np.sqrt(2)
        assert r["mean_vx"] == pytest.approx(mean, rel=1e-12, abs=1e-15)
        assert r["vx_ci95"] == pytest.approx([mean - half, mean + half], rel=1e-9, abs=1e-12)
        assert 0.0 <= r["fall_rate"] <= 1.0 and np.isfinite(r["tracking_error"])
    assert list(d.glob("*.png")) and list(d.glob("*.csv"))
    assert (d / "table.md").read_text().count("|") > 10


def test_plant_demo_runs_and_rl2ac_cuts_the_steady_error(tmp_path):
    """The demo's 5 s (README quickstart): on every joint, RL2AC's steady error is below a fifth of
    PD's, and the full variant leaves about twice the diagonal's (README, "full")."""
    assert cli.main(["--experiment", "plant", "--seconds", "5.0", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "plant" / "results.json").read_text())["rows"]
    assert {r["mode"] for r in rows} == {"baseline", "proposed"}
    err = {(r["condition"], r["mode"]): np.asarray(r["steady_err"]) for r in rows}
    assert set(err) == {(f"plant_{v}", m) for v in ("diagonal", "full") for m in ("baseline", "proposed")}
    for v in ("diagonal", "full"):
        base, prop = err[f"plant_{v}", "baseline"], err[f"plant_{v}", "proposed"]
        assert base.shape == (3,) and np.all(base > 0.05), base  # PD leaves d / Kp
        assert np.all(prop < base / 5), (v, prop, base)
    ratio = err["plant_full", "proposed"] / err["plant_diagonal", "proposed"]
    assert np.all((1.5 < ratio) & (ratio < 3.0)), ratio


def test_list(capsys):
    assert cli.main(["--list"]) == 0
    listed = capsys.readouterr().out
    for name in ("heavy_load", "payload_sweep", "stairs_payload", "leg_torque", "lateral_torque", "slow_motion",
                 "terrains", "gain_sweep"):
        assert name in listed


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--experiment", "nope"], "unknown experiment 'nope'; choose from: plant, heavy_load"),
        (["--experiment", "heavy_load", "--seconds", "-1"], "--seconds must be > 0"),
        (["--experiment", "heavy_load", "--num-robots", "0"], "--num-robots must be >= 1"),
        (["--experiment", "heavy_load", "--max-batch", "0"], "--max-batch must be >= 1"),
        (["--experiment", "heavy_load", "--variant", "tri"], "--variant must be"),
        (["--experiment", "heavy_load", "--checkpoint", "/no/such/ckpt"], "error:"),
    ],
)
def test_bad_cli_input_is_one_line_error(argv, match, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err


# ---- metrics by hand ----------------------------------------------------------------------------


def test_mean_ci95_by_hand():
    # x = 1, 2, 3: mean 2, s = 1, t(0.975, 2) = 4.303 -> half-width 4.303 / sqrt(3) = 2.4843
    m, (lo, hi) = metrics.mean_ci95([1.0, 2.0, 3.0])
    assert m == pytest.approx(2.0)
    assert hi - m == pytest.approx(4.303 / np.sqrt(3), rel=1e-6) and m - lo == pytest.approx(hi - m)
    assert metrics.mean_ci95([5.0]) == (5.0, (5.0, 5.0))


def test_velocity_and_falls_by_hand():
    dt = 0.5  # 4 steps = 2 s; warmup 0.5 s skips step 0
    v = np.array([[9.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    alive = np.array([[1, 1], [1, 1], [1, 0], [1, 0]], float)
    np.testing.assert_allclose(metrics.mean_velocity(v, alive, dt, warmup=0.5), [1.0, 1 / 3])
    np.testing.assert_allclose(metrics.fell(alive), [0.0, 1.0])
    np.testing.assert_allclose(metrics.time_to_fall(alive, dt), [np.inf, 1.5])  # fell on step 3
    v_xy = np.zeros((4, 2, 2))
    v_xy[..., 0] = 0.3
    # |(0.3, 0) - (0.5, 0)| = 0.2 while alive, |cmd| = 0.5 after the fall: robot 1 (0.2 + 0.5 + 0.5) / 3
    np.testing.assert_allclose(metrics.tracking_error(v_xy, np.array([0.5, 0.0]), alive, dt, warmup=0.5), [0.2, 0.4])


def test_path_gait_amplitude_by_hand():
    pos = np.array([[[1.0, 1.0, 0.3]], [[1.0, 2.0, 0.3]]])  # moved +1 in world y
    yaw = np.array([[np.pi / 2], [np.pi / 2]])  # facing +y: the move is straight ahead
    np.testing.assert_allclose(metrics.path_in_start_frame(pos, yaw)[-1, 0], [1.0, 0.0], atol=1e-12)
    contact = np.array([0, 1, 1, 0, 1, 0, 1, 1], float)[:, None, None] * np.ones((1, 1, 4))
    np.testing.assert_allclose(metrics.gait_frequency(contact, 0.25), np.full((1, 4), 3 / 2.0))  # 3 touch-downs in 2 s
    q = np.array([[0.1], [0.5], [-0.2]])[:, None, :]
    np.testing.assert_allclose(metrics.joint_amplitude(q), [[0.7]])


def test_height_gain_by_hand():
    z = np.array([[0.30, 0.30], [0.45, 0.40], [0.60, 0.10]])
    alive = np.array([[1, 1], [1, 0], [1, 0]], float)  # robot 1 fell on step 1
    np.testing.assert_allclose(metrics.height_gain(z, alive), [0.30, 0.10])
    np.testing.assert_allclose(metrics.max_height_gain(z, alive), [0.30, 0.10])
    # up a flight and down again: the height gained at the end is small, the highest point is not
    z = np.array([[0.30, 0.30], [0.65, 0.90], [0.35, 0.95]])
    np.testing.assert_allclose(metrics.height_gain(z, alive), [0.05, 0.60])
    np.testing.assert_allclose(metrics.max_height_gain(z, alive), [0.35, 0.60])  # robot 1: not after its fall


def test_stairs_and_terrain_sweeps_run_on_their_tiles(all_outputs):
    stairs = json.loads((all_outputs / "stairs_payload" / "results.json").read_text())
    assert {tuple(r["terrain"]) for r in stairs["rows"]} == {("stairs", "stairs_up", -1)}
    assert [r["value"] for r in stairs["rows"] if r["mode"] == "baseline"] == list(range(4, 18))
    terr = json.loads((all_outputs / "terrains" / "results.json").read_text())
    assert [r["terrain"][1] for r in terr["rows"] if r["mode"] == "proposed"] == list(experiments.FIG22_ORDER)


def _made_up_rows(conds, seed):
    """A summary row per (condition, mode) with a random tracking error, for the reports' tests."""
    rng = np.random.default_rng(seed)
    rows = []
    for c in conds:
        for mode in c.modes:
            err = float(rng.uniform(0.1, 0.5))
            rows.append(dict(condition=c.name, mode=mode, value=None, num_robots=4, mean_vx=0.5 - err,
                             vx_ci95=[np.float64(0.4 - err), np.float64(0.6 - err)], fall_rate=0.0, tracking_error=err,
                             settings=sweeps.mode_settings(c, mode) if sweeps.MODE_SPECS[mode].adapt else None))
    return rows


def test_compensators_report_picks_each_laws_best_grid_point(tmp_path):
    """The compensators experiment's conditions cover every law and grid point per disturbance,
    and its report takes each law's least-tracking-error setting (rows made up here)."""
    from rl2ac_jax.controller import ROBUST_SETTINGS as ROBUST

    conds = experiments.compensators()
    points = [p for c in conds for p, _ in grid_axes.points(c)]  # the integral laws' grids: one condition each
    n_disturbances = 1 + len(experiments.COMPENSATOR_DISTURBANCES)  # the nominal robot runs the grids too
    assert sum(bool(c.grid) for c in conds) == len(experiments.INTEGRAL_LAWS) * n_disturbances
    names = [c.name for c in points]
    assert len(names) == len(set(names))
    ki_tau = len(experiments.GRID_KI) * len(experiments.GRID_TAU_I)
    leaks = {law: len(experiments.GRID_SWING_LEAK[law]) for law in experiments.INTEGRAL_LAWS}
    assert leaks == {"integral": 1, "integral_now": 2}  # integral_now held and leaking in swing
    assert experiments.GRID_INERTIA_SCALE == (1.0, 0.0)  # the DOB with and without its stance damping
    per = 2 * len(experiments.GRID_KAPPA) * len(experiments.GRID_LAMBDA0) + ki_tau * sum(leaks.values()) + len(
        experiments.GRID_CUTOFF) * len(experiments.GRID_INERTIA_SCALE) + 1 + 1  # + default, robust
    assert len(points) == per * n_disturbances
    rows = _made_up_rows(points, seed=0)
    lines = experiments._report_compensators([], rows, tmp_path)
    text = "\n".join(lines)
    for name in experiments.COMPENSATOR_DISTURBANCES:
        assert (tmp_path / f"{name}.png").exists()
        for law in experiments.INTEGRAL_LAWS:  # each its own grid: integral_now's rows are not integral's
            grid = [r for r in rows if r["condition"].startswith(f"{name}|{law}|")]
            assert len(grid) == ki_tau * leaks[law]
            best = min(grid, key=lambda r: r["tracking_error"])
            leak = f"swing_leak={best['settings']['swing_leak']:g}, " if leaks[law] > 1 else ""
            want = (f"| {name} | {law} (best of grid) | ki={best['settings']['ki']:g}, {leak}"
                    f"tau_i_max={best['settings']['tau_i_max']:g} |")
            assert want in text, want
            assert f"| {name} | {law} (default) | env defaults |" in text
        dobs = [r for r in rows if r["condition"].startswith(f"{name}|dob|")]
        assert sorted({r["settings"].get("inertia_scale", 1.0) for r in dobs}) == [0.0, 1.0]
        rl = [r for r in rows if r["condition"].startswith(f"{name}|rl2ac|") and not r["condition"].endswith("|robust")]
        rob = next(r for r in rows if r["condition"] == f"{name}|rl2ac|robust")
        assert rob["settings"] == ROBUST and f"| {name} | proposed (robust, leaky) | " + ", ".join(
            f"{k}={v:g}" for k, v in sorted(ROBUST.items())) + f" | {rob['mean_vx']:.3f}" in text
        assert {r["settings"]["k0"] for r in rl} == {20.0, experiments.FAST_START_19KG["k0"]}
        b = min(rl, key=lambda r: r["tracking_error"])["settings"]
        assert ", ".join(f"{k}={v:g}" for k, v in sorted(b.items())) in text
    # every law also runs, at its default, on the undisturbed robot (does it leave the gait alone?)
    assert set(conds[0].modes) == set(experiments.COMPENSATOR_MODES) and conds[0].name == "nominal"
    for law in experiments.COMPENSATOR_MODES:
        assert f"| nominal | {law} (default) |" in text, law
    assert "| nominal | proposed (robust, leaky) |" in text
    assert (tmp_path / "nominal.png").exists()
    # each disturbance's best grid setting per law, looked up on the undisturbed robots
    assert "What each disturbance's best setting costs undisturbed" in text
    by = {(r["condition"], r["mode"]): r for r in rows}
    for name in experiments.COMPENSATOR_DISTURBANCES:
        for grid_law, mode in (("rl2ac", "proposed"), ("integral", "integral"), ("integral_now", "integral_now"),
                               ("dob", "dob")):
            grid = [r for r in rows if r["condition"].startswith(f"{name}|{grid_law}|")
                    and not r["condition"].endswith("|robust")]
            best = min(grid, key=lambda r: r["tracking_error"])
            twin = by[("nominal" + best["condition"][len(name):], mode)]
            assert twin["settings"] == best["settings"]
            setting = ", ".join(f"{k}={v:g}" for k, v in sorted(best["settings"].items()))
            assert (f"| {name} | {mode} | {setting} | {twin['mean_vx']:.3f} [{twin['vx_ci95'][0]:.3f}, "
                    f"{twin['vx_ci95'][1]:.3f}] | {twin['fall_rate']:.2f} | {twin['tracking_error']:.3f} |") in text
    # without the nominal rows (--only) the section is left out, not filled with the wrong robots
    rest = [r for r in rows if not r["condition"].startswith("nominal")]
    assert not any("costs undisturbed" in ln for ln in experiments._report_compensators([], rest, tmp_path))
    only_nominal = [r for r in rows if r["condition"].startswith("nominal")]
    assert not any("costs undisturbed" in ln for ln in experiments._report_compensators([], only_nominal, tmp_path))


def test_gain_sweep_grids_gamma0_and_its_report_picks_the_best_point(tmp_path):
    """The gain sweep's conditions cover κ × λ0 × k0 × Γ0 start per disturbance, each a valid
    setting (Eq. 14: ‖Γ0‖ < k0; a fast start just below k0), and the report's per-disturbance best
    and robust default are the least-tracking-error grid points (rows made up here)."""
    from rl2ac_jax import controller as ctrl

    conds = experiments.gain_sweep()
    points = [p for c in conds for p, _ in grid_axes.points(c)]
    per = (len(experiments.GRID_KAPPA) * len(experiments.GRID_LAMBDA0) * len(experiments.GRID_K0)
           * len(experiments.GRID_START) + 1)
    assert len(points) == per * len(experiments.GAIN_DISTURBANCES)
    assert len(conds) == 2 * len(experiments.GAIN_DISTURBANCES)  # per disturbance: PD once, RL2AC's grid
    assert len({c.name for c in points}) == len(points)
    groups, rows = sweeps.rows(conds, 1)
    prop = [r for r in rows if r.adapt]
    for r in prop:
        ctrl.Params(**r.settings)  # raises on an invalid setting (Eq. 14)
    g0 = {(r.settings["k0"], r.settings["gamma0"]) for r in prop}
    for k0 in experiments.GRID_K0:
        assert (k0, 1.0) in g0 and (k0, experiments.FAST_START * k0) in g0, k0
    groups = made_up_groups(conds, seed=1)
    out = [sweeps.summary_row(g) for g in groups]
    text = "\n".join(experiments._report_gains(groups, out, tmp_path))
    for name in experiments.GAIN_DISTURBANCES:
        mine = [r for r in out if r["mode"] == "proposed" and r["condition"].startswith(f"{name}|")]
        b = min(mine, key=lambda r: r["tracking_error"])["settings"]
        assert f"| {name} |" in text and f"{b['kappa']:g}, {b['lambda0']:g}, {b['k0']:g}, {b['gamma0']:g}" in text
    assert (tmp_path / "tracking_error_k0_200_fast.png").exists()
    with open(tmp_path / "gain_sweep.csv") as f:  # the CI as two numbers, not a list's repr
        rec = list(csv.DictReader(f))
    assert len(rec) == len(out)
    assert all(float(r["vx_lo"]) <= float(r["mean_vx"]) <= float(r["vx_hi"]) for r in rec)


def test_leakage_sweep_grids_sigma_and_its_report_picks_the_best_point(tmp_path):
    """The leakage sweep covers κ × λ0 × k0 × σ (σ = 0, the paper's law, included) per disturbance, the
    undisturbed robot among them, each a valid setting; its report names each disturbance's best
    σ = 0 and σ > 0 points and the best mean score (rows made up here)."""
    from rl2ac_jax import controller as ctrl

    conds = experiments.leakage_sweep()
    points = [p for c in conds for p, _ in grid_axes.points(c)]
    per = (len(experiments.GRID_KAPPA_LEAK) * len(experiments.GRID_LAMBDA0_LEAK) * len(experiments.GRID_K0_LEAK)
           * len(experiments.GRID_SIGMA) + 1)
    assert len(points) == per * len(experiments.LEAK_DISTURBANCES) and "none" in experiments.LEAK_DISTURBANCES
    assert len({c.name for c in points}) == len(points)
    assert 0.0 in experiments.GRID_SIGMA and max(experiments.GRID_SIGMA) > 0
    groups, rows = sweeps.rows(conds, 1)
    prop = [r for r in rows if r.adapt]
    assert {float(r.settings["sigma"]) for r in prop} == set(experiments.GRID_SIGMA)
    for r in prop:
        ctrl.Params(**r.settings)  # raises on an invalid setting
    groups = made_up_groups(conds, seed=2)
    out = [sweeps.summary_row(g) for g in groups]
    text = "\n".join(experiments._report_leakage(groups, out, tmp_path))
    score = {}
    for r in out:
        if r["mode"] == "proposed":
            key = tuple(r["settings"][k] for k in ("kappa", "lambda0", "k0", "sigma"))
            score.setdefault(key, []).append(r["tracking_error"])
    k = min(score, key=lambda k: np.mean(score[k]))
    assert f"the best-scoring setting (κ {k[0]:g}, λ0 {k[1]:g}, k0 {k[2]:g}, σ {k[3]:g})" in text
    for name in experiments.LEAK_DISTURBANCES:
        mine = [r for r in out if r["mode"] == "proposed" and r["condition"].startswith(f"{name}|")]
        b0 = min((r for r in mine if r["settings"]["sigma"] == 0), key=lambda r: r["tracking_error"])["settings"]
        b1 = min((r for r in mine if r["settings"]["sigma"] > 0), key=lambda r: r["tracking_error"])["settings"]
        row = next(line for line in text.splitlines() if line.startswith(f"| {name} |"))
        assert f"(κ {b0['kappa']:g}, λ0 {b0['lambda0']:g}, k0 {b0['k0']:g}, σ 0)" in row, row
        assert f"σ {b1['sigma']:g})" in row, row
    assert (tmp_path / "tracking_error_l3_k0_20.png").exists()


def test_rl2ac_settings_word_robust_is_the_leaky_default_and_later_entries_override_it():
    from rl2ac_jax import controller as ctrl

    assert experiments.parse_rl2ac_settings("robust") == ctrl.ROBUST_SETTINGS
    assert ctrl.ROBUST_SETTINGS["sigma"] > 0  # the leakage that stops K̂'s drift (RESULTS.md)
    ctrl.Params(**ctrl.ROBUST_SETTINGS)  # a valid setting
    got = experiments.parse_rl2ac_settings("robust, sigma=0.5,k_hat_max=30")
    assert got == {**ctrl.ROBUST_SETTINGS, "sigma": 0.5, "k_hat_max": 30.0}
    with pytest.raises(ValueError, match="or the word robust"):
        experiments.parse_rl2ac_settings("robustly")


def test_compensators_report_names_each_disturbances_winner_and_margin():
    """The winners table takes each law at its best setting (default, grid or robust), ranks them by
    tracking error, and says whether the winner's CI is apart from the runner-up's (made-up rows)."""
    def row(cond, mode, err, half=0.01, fall_rate=0.0, **kw):
        return dict(condition=cond, mode=mode, mean_vx=0.5 - err, vx_ci95=[0.4, 0.6], fall_rate=fall_rate,
                    tracking_error=err, tracking_error_ci95=[err - half, err + half], settings=None, **kw)

    rows = [row("payload_10kg", "baseline", 0.20), row("payload_10kg", "proposed", 0.15),
            row("payload_10kg|rl2ac|k1.2|l0.3", "proposed", 0.09),  # RL2AC's best: its grid
            row("payload_10kg|integral|ki25|t5", "integral", 0.12),
            row("payload_10kg", "no_composite", 0.01),  # an ablation: not a law of its own here
            row("payload_10kg", "dob", 0.30),
            row("dumbbell_3kg_right", "baseline", 0.085, half=0.004),
            row("dumbbell_3kg_right|rl2ac|robust", "proposed", 0.080, half=0.004),  # inside PD's CI
            row("dumbbell_3kg_right|integral_now|ki25|t5", "integral_now", 0.095)]
    lines = experiments._law_winners(rows)
    text = "\n".join(lines)
    assert "| payload_10kg | RL2AC | 0.090 [0.080, 0.100] | 0.410, 0.00 | integral | 0.120 [0.110, 0.130] |" in text
    assert "| 0.030 | yes |" in text.split("payload_10kg")[1].splitlines()[0]
    dumb = next(ln for ln in lines if ln.startswith("| dumbbell_3kg_right |"))
    assert dumb.startswith("| dumbbell_3kg_right | RL2AC | 0.080") and "| PD | 0.085" in dumb and dumb.endswith("| 0.005 | no |")
    assert experiments._law_winners([row("payload_10kg", "baseline", 0.2)]) == []  # one law: nothing to rank
    assert not any("fewest falls" in ln for ln in lines)  # nobody falls here
    # where most of the winner's robots fall, the note names the law with the fewest falls
    down = [row("rf_torque_hip_mirrored", "baseline", 0.70, fall_rate=0.85),
            row("rf_torque_hip_mirrored|integral_now|ki100|t5", "integral_now", 0.47, fall_rate=0.75),
            row("rf_torque_hip_mirrored|dob|wc80", "dob", 0.49, fall_rate=0.98),
            row("rf_torque_hip_mirrored|integral|ki400|t15", "integral", 0.52, fall_rate=0.60)]
    note = experiments._law_winners(down)[-1]
    assert "rf_torque_hip_mirrored (integral_now 75% down; fewest falls: integral, 60%)" in note


def test_group_metrics_of_two_robots_by_hand():
    """sweeps.group over [T=4, R=2] records, dt 0.5 s, warmup 0.5 s (step 0 skipped); robot 1
    falls at step 2. Every per-robot metric and the mean traces, worked out by hand."""
    from eval import rollout as eval_rollout

    T, R = 4, 2
    z = lambda *s: np.zeros((T, R) + s)  # noqa: E731
    v = z(3)
    v[..., 0] = [[9.0, 1.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]]
    v[..., 1] = 0.1
    alive = np.array([[1, 1], [1, 1], [1, 0], [1, 0]], float)
    pos = z(3)
    pos[:, 0, 1] = [0.0, 0.1, 0.2, 0.3]  # robot 0 moves 0.3 m along world +y, heading 3 rad at the start
    pos[:, :, 2] = [[0.30, 0.30], [0.35, 0.32], [0.40, 0.10], [0.38, 0.05]]  # robot 1 sinks on after its fall
    yaw = z()
    yaw[:, 0] = [3.0, 3.1, -3.1, -3.0]  # across +-pi: unwrapped 3.0 .. 2 pi - 3.0, a drift of 2 pi - 6
    contact = z(4)
    contact[:, 0, 0] = [0, 0, 1, 0]  # after the warmup: one touch-down in 3 steps (1.5 s)
    q = z(12)
    q[:, 1, 5] = [5.0, 0.2, -0.1, 0.4]  # after the warmup: amplitude 0.5 (step 0's 5.0 skipped)
    k_hat = z(12)
    k_hat[:, 1, :] = 2.0
    rec = eval_rollout.Record(v_body=v, w_z=z(), pos=pos, yaw=yaw, gravity=z(3), com_xy=z(2), q=q, q_ref=z(12),
                              a=z(12), k_hat=k_hat, tau_comp=z(12), contact=contact, alive=alive)
    g = sweeps.group(sweeps.Condition("c", None, command=(0.5, 0.0, 0.0)), "proposed", rec, dt=0.5, warmup=0.5)
    p = g.per_robot
    np.testing.assert_allclose(p["mean_vx"], [1.0, 2.0 / 3.0])  # robot 1: (2 + 0 + 0) / 3
    np.testing.assert_allclose(p["mean_vy"], [0.1, 0.1 / 3.0])
    e0, e1 = np.hypot(0.5, 0.1), np.hypot(1.5, 0.1)  # |v - cmd| alive; |cmd| = 0.5 after the fall
    np.testing.assert_allclose(p["tracking_error"], [e0, (e1 + 0.5 + 0.5) / 3.0])
    np.testing.assert_array_equal(p["fell"], [0.0, 1.0])
    np.testing.assert_allclose(p["time_to_fall"], [np.inf, 1.5])
    # its start frame's y axis is (-sin 3, cos 3): lateral 0.3 cos 3 (about -0.297)
    np.testing.assert_allclose(p["lateral_deviation"], [0.3 * np.cos(3.0), 0.0], atol=1e-12)
    np.testing.assert_allclose(p["yaw_drift"], [2 * np.pi - 6.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p["height_gain"], [0.08, -0.20], atol=1e-12)  # robot 1: at its fall
    np.testing.assert_allclose(p["max_height_gain"], [0.10, 0.02], atol=1e-12)
    np.testing.assert_allclose(p["gait_frequency"][:, 0], [1 / 1.5, 0.0])
    np.testing.assert_allclose(p["joint_amplitude"][:, 5], [0.0, 0.5])
    np.testing.assert_array_equal(p["diverged"], [0.0, 0.0])
    np.testing.assert_allclose(g.mean_trace["vx"], [5.0, 1.5, 1.5, 1.5])
    np.testing.assert_allclose(g.mean_trace["alive"], [1.0, 1.0, 0.5, 0.5])
    np.testing.assert_allclose(g.mean_trace["k_hat"][:, 0], 1.0)
    np.testing.assert_array_equal(g.sample["pos"], pos[:, 0])  # robot 0's
    row = sweeps.summary_row(g)
    assert row["mean_vx"] == pytest.approx((1.0 + 2.0 / 3.0) / 2) and row["fall_rate"] == 0.5
    assert row["time_to_fall"] == pytest.approx(1.5) and row["num_robots"] == 2
    assert row["yaw_drift"] == pytest.approx((2 * np.pi - 6.0) / 2) and row["climb_rate"] == 0.0


def test_merge_of_two_parts_gives_the_rows_of_one_run(all_outputs, tmp_path, capsys):
    """eval.merge: heavy_load run as two parts (--conditions) merges to the rows of the one run of
    all its conditions (paired robots: a robot's reset key is not a function of its batch); the
    parts' order does not matter; each mismatch is a one-line error."""
    from eval import merge

    common = ["--experiment", "heavy_load", "--checkpoint", "untrained", "--num-robots", "2", "--seconds", "0.04",
              "--max-batch", "32"]
    for part, conds in (("p1", "nominal"), ("p2", "payload_19kg,payload_19kg_fast_start")):
        assert cli.main(common + ["--conditions", conds, "--out", str(tmp_path / part)]) == 0
    p1, p2 = (merge.load_part(tmp_path / p / "heavy_load") for p in ("p1", "p2"))
    merged = merge.merge([p2, p1])
    one = json.loads((all_outputs / "heavy_load" / "results.json").read_text())
    assert [(r["condition"], r["mode"]) for r in merged["rows"]] == [(r["condition"], r["mode"]) for r in one["rows"]]
    for got, want in zip(merged["rows"], one["rows"]):
        for key in ("mean_vx", "fall_rate", "tracking_error", "vx_ci95"):
            assert got[key] == pytest.approx(want[key], rel=1e-5, abs=1e-7), (got["condition"], key)
    s = merged["settings"]
    assert s["only"] == "nominal,payload_19kg,payload_19kg_fast_start"
    assert s["wall_s"] == pytest.approx(p1[1]["settings"]["wall_s"] + p2[1]["settings"]["wall_s"], abs=0.02)
    assert [p["conditions"] for p in s["parts"]] == ["nominal", "payload_19kg,payload_19kg_fast_start"]
    assert merge.main([str(tmp_path / "p2" / "heavy_load"), str(p1[0]), "--out", str(tmp_path / "m")]) == 0
    written = json.loads((tmp_path / "m" / "heavy_load" / "results.json").read_text())
    assert written["rows"] == json.loads(json.dumps(merged["rows"], default=float))
    md = (tmp_path / "m" / "heavy_load" / "table.md").read_text()
    assert "Merged from 2 runs: nominal (" in md and "| payload_19kg_fast_start | proposed | 2 |" in md
    assert "need the rollouts' traces" in md  # heavy_load's figures are not redrawn from rows

    def refused(parts, match):
        with pytest.raises(ValueError, match=match):
            merge.merge(parts)

    refused([p1, p1], "also in")
    refused([p1], "at least two")
    other = (p2[0], dict(p2[1], settings=dict(p2[1]["settings"], num_robots=4)))
    refused([p1, other], "settings.num_robots is 4")
    gpu = (p2[0], dict(p2[1], settings=dict(p2[1]["settings"], device=dict(p2[1]["settings"]["device"], platform="gpu"))))
    refused([p1, gpu], "mix devices")
    refused([p1, (p2[0], dict(p2[1], experiment="payload_sweep"))], "merge one experiment's parts")
    with pytest.raises(ValueError, match="no results.json there"):
        merge.load_part(tmp_path / "nowhere")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a readable results.json"):
        merge.load_part(tmp_path / "bad.json")
    capsys.readouterr()
    assert merge.main([str(p1[0]), str(p1[0])]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err


def test_merge_redraws_the_compensators_report_from_the_parts_rows(tmp_path):
    """A report that reads only rows (compensators) is rebuilt on the merged rows: the undisturbed
    price needs the nominal part beside the disturbed ones, which neither part has alone."""
    from eval import merge

    points = [p for c in experiments.compensators() for p, _ in grid_axes.points(c)]
    rows = [dict(r, time_to_fall=None) for r in _made_up_rows(points, seed=1)]
    nominal = [r for r in rows if r["condition"].startswith("nominal")]
    rest = [r for r in rows if not r["condition"].startswith("nominal")]
    settings = {"seconds": 10.0, "num_robots": 4, "seed": 0, "variant": "diagonal", "keep_modes": None,
                "rl2ac_settings": None, "fall_height": 0.0, "policy": "made up", "paper": "not in the paper",
                "device": io.device_info()}
    parts = [(tmp_path / f"{n}.json", {"experiment": "compensators", "rows": r,
                                       "settings": dict(settings, only=n, wall_s=1.5)})
             for n, r in (("rest", rest), ("nominal", nominal))]
    for part in (nominal, rest):  # alone, neither part prices the winners on the undisturbed robots
        assert not any("costs undisturbed" in ln for ln in experiments._report_compensators([], part, tmp_path))
    folder = merge.write(merge.merge(parts), tmp_path / "m")
    md = (folder / "table.md").read_text()
    assert "costs undisturbed" in md and "Which law wins" in md and "Merged from 2 runs: nominal (1.5 s); rest" in md
    assert (folder / "payload_19kg.png").exists() and (folder / "compensators.csv").exists()
    assert json.loads((folder / "results.json").read_text())["rows"][0]["condition"] == "nominal"
