"""Gradients of a disturbed rollout with respect to RL2AC's settings (eval/tune_loss.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.a1 import disturbance as D
from eval import plant
from eval import tune_loss as T
from eval.policies import untrained_policy
from rl2ac_jax import controller as C


def _plant_loss(theta, strength=0.8):
    """Mean squared q - q_r of the toy plant under a disturbance, settings from theta [4]."""
    base = C.Params(kp=20.0, kd=2.0, kappa=1.0, lambda0=3.0, k0=50.0, gamma0=5.0)
    err, _, _ = plant.rollout(T.with_theta(base, theta), jnp.array([3.0, -2.0, 4.0]), True, 0.5, strength=strength)
    return jnp.mean(err ** 2)


def test_plant_gradient_matches_central_differences():
    """d loss / d log(kappa, lambda0, k0, gamma0) through 500 substeps of Eq. (9)-(15), in float64."""
    with jax.enable_x64(True):
        theta = jnp.log(jnp.array([1.0, 3.0, 50.0, 5.0]))
        grad = np.asarray(jax.jit(jax.grad(_plant_loss))(theta))
        h = 1e-4
        fd = np.array([(_plant_loss(theta.at[i].add(h)) - _plant_loss(theta.at[i].add(-h))) / (2 * h)
                       for i in range(4)])
    assert np.all(np.abs(fd) > 1e-6), fd  # every setting matters on this plant (kappa through eps)
    np.testing.assert_allclose(grad, fd, rtol=1e-3)


def test_plant_kappa_has_no_gradient_without_a_prediction_error():
    """strength 1: the measured torque is the commanded one, eps = 0 (Eq. 11), kappa does nothing."""
    with jax.enable_x64(True):
        grad = np.asarray(jax.grad(lambda th: _plant_loss(th, strength=1.0))(jnp.log(jnp.array([1.0, 3.0, 50.0, 5.0]))))
    assert grad[0] == 0.0 and np.all(np.asarray(grad[1:]) != 0.0), grad


def test_settings_stay_positive_and_bounded():
    theta = T.encode(dict(kappa=1.2, lambda0=3.0, k0=20.0, gamma0=1.0))
    np.testing.assert_allclose(list(T.settings_of(theta, 0.001).values()), [1.2, 3.0, 20.0, 1.0], rtol=1e-6)
    wild = T.settings_of(jnp.array([-30.0, 10.0, 0.0, 5.0]), 0.001)  # lambda0 e^10, gamma0 e^5 > k0 = 1
    assert wild["kappa"] > 0 and wild["lambda0"] == pytest.approx(1000.0)
    assert wild["gamma0"] == pytest.approx(T.GAMMA0_MARGIN)
    C.Params(**wild)  # the controller accepts what decode gives (dt lambda0 <= 1, |gamma0| < k0)
    full = T.settings_of(jnp.array([0.0, 0.0, np.log(20.0), np.log(19.0)]), 0.001, "full")
    assert full["gamma0"] == pytest.approx(T.GAMMA0_MARGIN * 20.0 / np.sqrt(12), rel=1e-5)  # |gamma0 I_12|_F < k0
    C.init(C.Params(variant="full", **full), 12)  # passes the full variant's Frobenius check
    # the grid's fast start (Gamma0 = 0.98 k0) is below the margin: Adam starts on it, not clipped to
    # below it (where the gradient in Gamma0 would be 0 and the start another point than the grid's)
    from eval import experiments as E

    fast = dict(kappa=1.2, lambda0=3.0, k0=200.0, gamma0=E.gamma0(200.0, "fast"))
    assert T.settings_of(T.encode(fast), 0.001) == pytest.approx(fast, rel=1e-5)
    with pytest.raises(ValueError, match="kappa=0.0 must be > 0"):
        T.encode(dict(kappa=0.0, lambda0=3.0, k0=20.0))
    with pytest.raises(ValueError, match="window"):
        T.LossConfig(window=-1)


# ---- through the A1 env (MJX): one robot, a few policy steps ----------------------------------

STEPS = 3


@pytest.fixture(scope="module")
def a1():
    env = T.tuning_env()
    dists = D.stack([D.payload(19.0)])
    model, in_axes = D.batch_model(env.mjx_model, dists)
    loss = T.make_loss(env, in_axes, STEPS)
    args = (untrained_policy(jax.random.PRNGKey(0)), model, jax.random.split(jax.random.PRNGKey(1), 1), dists,
            jnp.array([[0.5, 0.0, 0.0]]))
    # a large Gamma0 and k0: K_hat moves within 60 ms, so the settings change the loss
    theta = T.encode(dict(kappa=1.2, lambda0=3.0, k0=50.0, gamma0=20.0))
    # the truncation window as a traced argument: one gradient program for every window
    value_and_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))

    def grad(theta, *args, window=0):
        return value_and_grad(theta, *args, window=jnp.int32(window))

    return dict(env=env, in_axes=in_axes, loss=jax.jit(loss), grad=grad, args=args, theta=theta)


def test_a1_gradient_is_finite_and_agrees_in_sign_with_differences(a1):
    (value, aux), grad = a1["grad"](a1["theta"], *a1["args"], jnp.ones(1))
    grad = np.asarray(grad)
    assert np.isfinite(value) and np.all(np.isfinite(grad)), grad
    assert aux["costs"].shape == (STEPS,) and aux["fell"].shape == (1,)
    fd = {h: np.array([T.finite_difference(a1["loss"], a1["theta"], i, h, *a1["args"], jnp.ones(1))
                       for i in range(4)]) for h in (0.1, 0.05)}
    # where two step sizes agree on the sign and the difference is above float32 and contact noise
    # (~5e-6 here), the gradient must have that sign; at least two of the four settings qualify
    robust = (np.sign(fd[0.1]) == np.sign(fd[0.05])) & (np.abs(fd[0.05]) > 5e-6)
    assert robust.sum() >= 2, fd
    assert np.all(np.sign(grad[robust]) == np.sign(fd[0.05][robust])), (grad, fd)
    top = np.argmax(np.abs(fd[0.05]))  # the setting that matters most (gamma0 here): its size too
    np.testing.assert_allclose(grad[top], fd[0.05][top], rtol=0.25)


def test_truncated_windows_keep_the_loss_and_the_first_windows_gradient(a1):
    """window 1 of 3 steps: the same forward loss; the gradient is the truncated one, finite, and
    gamma0 (which acts through the reset's Gamma) still has one from the first window."""
    (value, _), grad = a1["grad"](a1["theta"], *a1["args"], jnp.ones(1), window=1)
    full_value = a1["loss"](a1["theta"], *a1["args"], jnp.ones(1))[0]
    np.testing.assert_allclose(float(value), float(full_value), rtol=1e-6)
    full_grad = np.asarray(a1["grad"](a1["theta"], *a1["args"], jnp.ones(1))[1])
    grad = np.asarray(grad)
    assert np.all(np.isfinite(grad)) and grad[3] != 0.0, grad
    assert not np.allclose(grad, full_grad), (grad, full_grad)  # the cut changes it


def test_held_out_candidates_with_different_gamma0_and_k0_share_a_batch(a1):
    """Rows of different settings in one batch: each robot's are validated as one robot's (a [B]
    gamma0 is not a per-joint one), the batch carries them per robot, bad ones still fail."""
    from eval import batch as batch_lib

    rows = [batch_lib.Row(group=g, disturbance=D.none(), adapt=True, settings=s) for g, s in
            enumerate([dict(kappa=1.0, k0=30.0, gamma0=6.0), dict(kappa=2.0, k0=5.0, gamma0=1.0, k_hat_max=4.0), {}])]
    params, axes = batch_lib.law_params(a1["env"], rows)
    np.testing.assert_allclose(np.asarray(params.gamma0), [6.0, 1.0, float(a1["env"].ctrl_params.gamma0)])
    kmax = float(a1["env"].ctrl_params.k_hat_max)
    np.testing.assert_allclose(np.asarray(params.k_hat_max), [kmax, 4.0, kmax])  # the K_hat bound, per robot
    np.testing.assert_allclose(np.asarray(params.k0), [30.0, 5.0, float(a1["env"].ctrl_params.k0)])
    assert axes.gamma0 == 0 and axes.kp is None
    bad = rows + [batch_lib.Row(group=3, disturbance=D.none(), adapt=True, settings=dict(k0=5.0, gamma0=6.0))]
    with pytest.raises(ValueError, match="gamma0"):
        batch_lib.law_params(a1["env"], bad)
    with pytest.raises(ValueError, match="k_hat_max"):
        batch_lib.law_params(a1["env"], rows + [batch_lib.Row(group=3, disturbance=D.none(), settings=dict(k_hat_max=-1.0))])


def test_a1_gradient_is_zero_when_the_adapt_gate_is_off(a1):
    """adapt = 0: the compensation is off (stance * K_hat phi = 0), the settings cannot matter."""
    (value, _), grad = a1["grad"](a1["theta"], *a1["args"], jnp.zeros(1))
    assert np.isfinite(value)
    np.testing.assert_array_equal(np.asarray(grad), np.zeros(4))


# ---- the experiment's glue: its report and its command line -------------------------------------


def _row(mode, vx, settings):
    return {"mode": mode, "mean_vx": vx, "vx_ci95": [vx - 0.01, vx + 0.01], "fall_rate": 0.25,
            "tracking_error": 0.5 - vx, "settings": settings}


def test_report_lists_every_way_of_tuning_with_its_cost():
    from eval import tune

    tuned = dict(kappa=2.0, lambda0=1.5, k0=30.0, gamma0=3.0)
    payload = {"disturbance": "heavy_load", "skipped_steps": 1, "grid": [{}] * 45,
               "cost_s": {"gradient": 12.5, "grid": 40.0},
               "settings": {"policy": "p", "num_robots": 4, "steps": 3, "seconds": 1.0, "window": 0, "seed": 0,
                            "held_out_seed": 1000, "device": "cpu"},
               "held_out": {"pd": _row("baseline", 0.1, None),
                            "paper": _row("proposed", 0.2, dict(kappa=1.2, lambda0=3.0, k0=20.0)),
                            "grid_best": _row("proposed", 0.25, dict(kappa=4.5, lambda0=1.0, k0=50.0)),
                            "tuned": _row("proposed", 0.3, tuned)}}
    md = "\n".join(tune.report(payload))
    lines = {line.split("|")[1].strip(): line for line in md.splitlines() if line.startswith("| ") and "---" not in line}
    assert set(lines) >= {"pd", "paper", "grid_best", "tuned"}
    assert "| 2 | 1.5 | 30 | 3 | 0.300 | [0.290, 0.310] | 0.25 |" in lines["tuned"]
    assert "| — | — | — | — |" in lines["pd"]  # PD has no settings
    assert "gradient 12.5 s (3 gradient steps), grid 40.0 s (45 points in one batched program)" in md
    assert "Non-finite gradients skipped: 1" in md
    assert "selected" not in md  # an older results.json, before the validation pick
    # with the validation pick: which iterate won, and its cost
    payload["selection"] = {"step": 0, "of": 4, "validation_losses": [0.1, 0.2, 0.3, 0.4], "seed": 500,
                            "num_robots": 4}
    payload["cost_s"]["selection"], payload["compile_s"] = 3.0, {"selection": 20.0}
    payload["held_out"]["selected"] = _row("proposed", 0.25, dict(kappa=4.5, lambda0=1.0, k0=50.0))
    md = "\n".join(tune.report(payload))
    assert "the lowest of its 4 iterates" in md and "seed 500: the start (iterate 0)" in md
    assert "selection 3.0 s" in md and "selection 20.0 s)" in md and "| selected | 4.5 |" in md
    payload["selection"]["step"] = 2
    assert "after step 1 (iterate 2)" in "\n".join(tune.report(payload))


def test_selection_keeps_the_start_unless_an_iterate_beats_it_beyond_the_robots_noise():
    """select_iterate: the lowest of many equally good iterates is luck, and the start is kept; a
    real improvement is kept, even one smaller than the robots' spread (the test is paired); among
    several real ones, the lowest; non-finite iterates and a single robot never win."""
    from eval import tune

    rng = np.random.default_rng(0)
    difficulty = rng.gamma(2.0, 0.2, size=256)  # robots differ far more than the settings do
    same = difficulty + rng.normal(0.0, 0.05, size=(25, 256))  # 25 iterates, one mean
    pick = tune.select_iterate(same)
    assert pick["lowest"] != 0 and pick["step"] == 0 and not any(pick["beats_start"])
    assert pick["z"] == pytest.approx(2.865, abs=0.001)  # one-sided at 0.05 / 24
    better = same.copy()
    better[7] -= 0.02  # 0.02 below, against a robot spread of about 0.28: visible only paired
    better[12] -= 0.04
    pick = tune.select_iterate(better)
    assert pick["step"] == 12 and pick["beats_start"][7] and pick["beats_start"][12]
    assert pick["diff"][12] == pytest.approx(-0.04, abs=0.01) and pick["se"][12] < 0.01
    worse = better.copy()
    worse[12] = np.nan  # a non-finite iterate is not kept
    assert tune.select_iterate(worse)["step"] == 7 and tune.select_iterate(worse)["diff"][12] is None
    assert tune.select_iterate(better[:, :1])["step"] == 0  # one robot
    with pytest.raises(ValueError, match="must be \\[iterates, robots\\]"):
        tune.select_iterate(np.zeros(3))


@pytest.mark.parametrize("argv, message", [
    (["--experiment", "tune", "--tune-steps", "0"], "--tune-steps must be >= 1"),
    (["--experiment", "tune", "--tune-window", "-2"], "--tune-window >= 0"),
    (["--experiment", "tune", "--tune-from", "best"], "--tune-from must be 'grid' or 'paper'"),
])
def test_cli_rejects_bad_tuning_settings(argv, message, capsys):
    from eval.__main__ import main

    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_tune_config_names_the_flag_of_each_bad_setting():
    """eval.tune.TuneConfig: the one record of a tuning run's settings; each bad field is a
    ValueError that names its --tune-* flag, and run() takes nothing else."""
    import inspect

    from eval import tune

    for field, bad, flag in (("steps", 0, "--tune-steps"), ("steps", tune.VALIDATION_SEED_OFFSET, "--tune-steps"),
                             ("lr", 0.0, "--tune-lr"), ("window", -1, "--tune-window"),
                             ("start", "best", "--tune-from")):
        with pytest.raises(ValueError, match=f"tune: {flag}="):
            tune.TuneConfig(**{field: bad})
    assert list(inspect.signature(tune.run).parameters) == [
        "policy", "policy_label", "cond", "disturbance", "out", "config", "grid"]


def test_cli_rejects_an_unknown_disturbance():
    from eval.__main__ import main

    with pytest.raises(SystemExit, match="unknown --disturbance 'ice'; choose from: heavy_load"):
        main(["--experiment", "tune", "--disturbance", "ice", "--checkpoint", "untrained"])


def test_es_gradient_of_a_smooth_loss_is_its_gradient():
    """On a quadratic, smoothing changes nothing: the antithetic estimate converges to the gradient."""
    target = jnp.array([0.5, -1.0, 2.0, 0.0])
    loss = jax.jit(lambda th: (jnp.sum((th - target) ** 2 * jnp.arange(1.0, 5.0)), None))
    theta = jnp.zeros(4)
    est, mean_loss = T.es_gradient(loss, theta, jax.random.PRNGKey(0), 0.05, 400)
    exact = np.asarray(jax.grad(lambda th: loss(th)[0])(theta))
    assert np.linalg.norm(np.asarray(est) - exact) < 0.15 * np.linalg.norm(exact), (est, exact)
    assert mean_loss == pytest.approx(float(loss(theta)[0]), rel=0.01)
    with pytest.raises(ValueError, match="sigma"):
        T.es_gradient(loss, theta, jax.random.PRNGKey(0), 0.0, 4)
    # the perturbations as one vmapped program give the loop's estimate
    scaled = jax.jit(lambda th, s: (s * jnp.sum((th - target) ** 2 * jnp.arange(1.0, 5.0)), None))
    loop, loop_mean = T.es_gradient(scaled, theta, jax.random.PRNGKey(3), 0.1, 6, 2.0)
    many, many_mean = T.es_gradient(scaled, theta, jax.random.PRNGKey(3), 0.1, 6, 2.0,
                                    batched=jax.jit(T.es_batched(scaled)))
    np.testing.assert_allclose(np.asarray(many), np.asarray(loop), rtol=1e-5, atol=1e-6)
    assert many_mean == pytest.approx(loop_mean, rel=1e-5)


def test_es_gradient_sees_a_step_a_pathwise_gradient_cannot():
    """A loss with a jump (contact's kind): its pathwise gradient is 0, the smoothed one points down the step."""
    loss = jax.jit(lambda th: (jnp.where(th[0] > 0.0, 1.0, 0.0) + 0.0 * jnp.sum(th), None))
    theta = jnp.array([0.01, 0.0, 0.0, 0.0])
    assert float(jax.grad(lambda th: loss(th)[0])(theta)[0]) == 0.0
    est, _ = T.es_gradient(loss, theta, jax.random.PRNGKey(1), 0.1, 200)
    assert float(est[0]) > 1.0  # d/dx of the smoothed step, ~ 1 / (sigma sqrt(2 pi)) = 4


def test_tune_experiment_end_to_end(tmp_path):
    """`python -m eval --experiment tune`: Adam steps, the grid, the held-out sweep and the report
    (the smoothed gradient here: forward rollouts only, the cheapest program to compile)."""
    import json

    from eval.__main__ import main

    argv = ["--experiment", "tune", "--checkpoint", "untrained", "--num-robots", "1", "--seconds", "0.04",
            "--tune-steps", "2", "--tune-method", "es", "--tune-pairs", "1", "--out", str(tmp_path)]
    assert main(argv) == 0
    out = tmp_path / "tune_heavy_load_es"  # the smoothed gradient's folder, beside the pathwise one's
    payload = json.loads((out / "results.json").read_text())
    assert set(payload["held_out"]) == {"pd", "paper", "grid_best", "tuned", "selected"}
    assert payload["held_out"]["tuned"]["settings"] == pytest.approx(payload["tuned"])  # gamma0 reached the sweep
    # every iterate scored on the validation robots; "selected" is the lowest of them
    sel = payload["selection"]
    iterates = [r["settings"] for r in payload["curve"]] + [payload["tuned"]]
    assert sel["of"] == 3 and len(sel["validation_losses"]) == 3 and sel["seed"] == 500
    assert [r["validation_loss"] for r in payload["curve"]] == sel["validation_losses"][:2]
    assert sel["lowest"] == int(np.argmin(sel["validation_losses"]))
    assert sel["step"] == 0 and sel["beats_start"] == [False] * 3  # one robot: no spread to beat the start by
    assert payload["selected"] == pytest.approx(iterates[sel["step"]])
    assert payload["held_out"]["selected"]["settings"] == pytest.approx(payload["selected"])
    from eval import experiments as E

    n_grid = len(E.GRID_KAPPA) * len(E.GRID_LAMBDA0) * len(E.GRID_K0) * len(E.GRID_START)
    assert len(payload["curve"]) == 2 and len(payload["grid"]) == n_grid
    assert {r["gamma0"] for r in payload["grid"]} >= {1.0, E.FAST_START * max(E.GRID_K0)}
    start = payload["curve"][0]["settings"]
    assert any(abs(payload["tuned"][k] - start[k]) > 1e-4 for k in start)  # Adam moved theta
    assert payload["paper"] == {"kappa": 1.2, "lambda0": 3.0, "k0": 20.0, "gamma0": 1.0}
    assert (out / "learning_curve.png").stat().st_size > 0 and "| tuned |" in (out / "table.md").read_text()
    # the gradient starts from the grid's best point (--tune-from grid, the default)
    from eval import tune

    assert start == pytest.approx(tune.positive_start(payload["grid_best"]), rel=1e-5)
    best = min(payload["grid"], key=lambda r: r["loss"])
    assert payload["grid_best"] == {k: best[k] for k in ("kappa", "lambda0", "k0", "gamma0")}
    # each stage names the device it ran on; the validation robots' scores are kept in progress.json
    from eval import io

    here = io.device_label(io.device_info())
    assert payload["settings"]["stage_devices"] == dict.fromkeys(("grid", "gradient", "selection", "held_out"), here)
    # interrupted in the held-out sweep: the rerun scores no iterate again (other losses there would show it)
    progress = json.loads((out / "progress.json").read_text())
    assert progress["selection"]["losses"] == sel["validation_losses"]
    progress["selection"]["losses"] = [7.0, 8.0, 9.0]
    progress["devices"]["selection"] = "another card"
    (out / "progress.json").write_text(json.dumps(progress))
    assert main(argv) == 0
    rerun = json.loads((out / "results.json").read_text())
    assert rerun["selection"]["validation_losses"] == [7.0, 8.0, 9.0]
    assert [r["loss"] for r in rerun["curve"]] == [r["loss"] for r in payload["curve"]]  # not rerun either
    assert rerun["settings"]["stage_devices"]["selection"] == "another card"
    progress["selection"]["losses"] = sel["validation_losses"]
    (out / "progress.json").write_text(json.dumps(progress))
    # interrupted after its first gradient step: the same command resumes from progress.json
    progress = json.loads((out / "progress.json").read_text())
    assert len(progress["gradient"]["curve"]) == 2 and progress["grid"]["rows"] == payload["grid"]
    first = payload["curve"][0]
    progress["gradient"]["curve"] = progress["gradient"]["curve"][:1]
    # theta after step 0: the settings step 1 was taken at (curve[1]), which the resumed step 1 must use
    after_first = payload["curve"][1]["settings"]
    progress["gradient"]["theta"] = [float(np.log(after_first[k])) for k in ("kappa", "lambda0", "k0", "gamma0")]
    (out / "progress.json").write_text(json.dumps(progress))
    (out / "results.json").unlink()
    assert main(argv) == 0
    again = json.loads((out / "results.json").read_text())
    assert again["grid"] == payload["grid"] and again["curve"][0] == first  # neither rerun
    assert len(again["curve"]) == 2 and "compile_s" in again["curve"][1]  # step 1 ran in this process
    assert again["curve"][1]["loss"] == pytest.approx(payload["curve"][1]["loss"], rel=1e-4, abs=1e-6)
    assert again["curve"][1]["settings"] == pytest.approx(after_first, rel=1e-5)  # it resumed from that theta
    assert "selection" in json.loads((out / "progress.json").read_text())  # scored anew after the new step
    # another start (a gradient setting): the grid's scores are kept, the gradient starts over
    assert main(argv[:-2] + ["--tune-from", "paper", "--out", str(tmp_path)]) == 0
    fresh = json.loads((out / "results.json").read_text())
    assert fresh["curve"][0]["settings"] == pytest.approx(fresh["paper"], rel=1e-5)
    assert fresh["grid"] == payload["grid"] and "compile_s" in fresh["curve"][0]  # grid kept, step 0 ran here
    (out / "progress.json").write_text("{not json")
    assert main(argv) == 2  # a corrupt progress file: a one-line error, the file left for the user
    assert (out / "progress.json").read_text() == "{not json"


def test_tune_progress_file_errors_in_one_line(tmp_path):
    from eval import tune

    path = tmp_path / "progress.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="progress.json is not readable JSON .*delete it to start over"):
        tune._load_progress(path, {"a": 1})
    path.write_text('{"key": {"a": 2}, "grid": [1], "gradient": null}')
    assert tune._load_progress(path, {"a": 1}) == {"key": {"a": 1}, "grid": None, "gradient": None}
    path.write_text('{"key": {"a": 1}, "grid": {"best": 1}, "gradient": null}')
    assert tune._load_progress(path, {"a": 1})["grid"] == {"best": 1}
    # only a gradient setting differs: the grid is kept, the gradient dropped; another setting: neither
    path.write_text('{"key": {"a": 1, "lr": 0.1}, "grid": {"best": 1}, "gradient": {"theta": [0]}, '
                    '"selection": {"losses": [1]}, "devices": {"grid": "G", "gradient": "D", "selection": "S"}}')
    assert tune._load_progress(path, {"a": 1, "lr": 0.2}) == {"key": {"a": 1, "lr": 0.2}, "grid": {"best": 1},
                                                             "gradient": None, "devices": {"grid": "G"}}
    same = tune._load_progress(path, {"a": 1, "lr": 0.1})
    assert same["gradient"] == {"theta": [0]} and same["selection"] == {"losses": [1]}
    assert same["devices"] == {"grid": "G", "gradient": "D", "selection": "S"}
    assert tune._load_progress(path, {"a": 2, "lr": 0.1})["grid"] is None


def test_grid_points_run_batched_as_they_run_one_by_one(a1, monkeypatch):
    """The grid's one vmapped program (lax.map in batches over points, 2 robots each) gives each
    point and robot the loss of that robot's own rollout at that point, and grid_tuning's rows and
    best are read from it."""
    from eval import sweeps, tune
    from eval.tune import grid as grid_lib

    env, policy = a1["env"], a1["args"][0]
    cond = sweeps.Condition("payload_19kg", D.payload(19.0), settings=dict(kappa=1.2, lambda0=3.0, k0=20.0))
    _, in_axes, keys, _, command, adapt = tune._batch(env, cond, 2, 0)
    params_loss = T.make_params_loss(env, in_axes, STEPS)  # 2 robots x 3 steps: the axes cannot be mistaken
    grid = [(1.2, 3.0, 20.0, 1.0), (0.05, 0.3, 200.0, 196.0), (25.0, 1.0, 5.0, 4.9)]
    loss, aux, cost, compile_s = tune.score_points(env, params_loss, policy, cond, 2, grid, 0, robots_per_batch=4)
    # with more than one robot: per-robot aux [G, B], per-step costs [G, T], the loss the mean of both
    assert loss.shape == (3,) and aux["mean_vx"].shape == aux["fell"].shape == aux["robot_loss"].shape == (3, 2)
    assert aux["costs"].shape == (3, STEPS) and cost >= 0 and compile_s > 0
    np.testing.assert_allclose(loss, aux["robot_loss"].mean(1), rtol=1e-5)
    np.testing.assert_allclose(loss, aux["costs"].mean(1), rtol=1e-5)
    # each robot of each point scores as it does alone (a1's one-robot loss: the same 19 kg model, robot i's key)
    _, single_model, _, single_dists, _ = a1["args"]
    for g, (kappa, lambda0, k0, gamma0) in enumerate(grid):
        theta = T.encode(dict(kappa=kappa, lambda0=lambda0, k0=k0, gamma0=gamma0))
        for i in range(2):
            value, aux1 = a1["loss"](theta, policy, single_model, keys[i:i + 1], single_dists, command[i:i + 1],
                                     adapt[i:i + 1])
            np.testing.assert_allclose(float(value), aux["robot_loss"][g, i], rtol=1e-4, atol=1e-7)
            np.testing.assert_allclose(float(aux1["mean_vx"][0]), aux["mean_vx"][g, i], rtol=1e-4, atol=1e-6)
            assert float(aux1["fell"][0]) == aux["fell"][g, i]
        assert aux["robot_loss"][g, 0] != aux["robot_loss"][g, 1]  # two different robots
    # grid_tuning's rows and best from that program's output (not compiled again)
    monkeypatch.setattr(grid_lib, "score_points", lambda *args, **kwargs: (loss, aux, cost, compile_s))
    best, rows, _, _ = tune.grid_tuning(env, params_loss, policy, cond, 2, grid, 0, robots_per_batch=4)
    for g, row in enumerate(rows):
        assert row["loss"] == pytest.approx(float(loss[g]))
        assert row["mean_vx"] == pytest.approx(float(np.mean(aux["mean_vx"][g])))
        assert row["fall_rate"] == pytest.approx(float(np.mean(aux["fell"][g])))
    assert best == dict(zip(("kappa", "lambda0", "k0", "gamma0"), grid[int(np.argmin(loss))]))


def test_tune_only_names_a_condition_of_the_disturbance(capsys):
    """--only picks the condition to tune on; a name the experiment lacks is a one-line error that
    lists the ones it has."""
    from eval.__main__ import main

    with pytest.raises(SystemExit, match="--only 'nosuch' names no condition of leg_torque .*rf_torque_hip_mirrored"):
        main(["--experiment", "tune", "--disturbance", "leg_torque", "--only", "nosuch", "--checkpoint", "untrained"])


def test_resuming_more_steps_than_asked_for_is_a_one_line_error(a1):
    from eval import sweeps, tune

    theta = np.log([1.2, 3.0, 20.0, 1.0])
    leaves = [np.zeros(4).tolist()] * 2  # any: the check on the steps comes first
    resume = {"theta": theta.tolist(), "opt_state": [[0]] + leaves, "curve": [{}] * 3, "skipped": 0}
    cond = sweeps.Condition("payload_19kg", D.payload(19.0), settings=dict(kappa=1.2, lambda0=3.0, k0=20.0))
    with pytest.raises(ValueError, match="holds 3 gradient steps, more than --tune-steps=2; pass --tune-steps 3"):
        tune.gradient_tuning(a1["env"], None, None, cond, 1, 2, 0.1, 0, resume=resume)


def test_a_grid_point_with_kappa_zero_starts_adam_just_above_it():
    """The grid has kappa = 0 (no composite term), which log(settings) cannot hold: Adam starts
    there from START_FLOOR; the other settings are kept."""
    from eval import tune

    got = tune.positive_start({"kappa": 0.0, "lambda0": 0.3, "k0": 200.0, "gamma0": 196.0})
    assert got == {"kappa": tune.START_FLOOR, "lambda0": 0.3, "k0": 200.0, "gamma0": 196.0}
    T.encode(got)  # log-parametrisable now
    with pytest.raises(ValueError, match="kappa=0.0 must be > 0"):
        T.encode({"kappa": 0.0, "lambda0": 0.3, "k0": 200.0, "gamma0": 196.0})


def test_tune_selection_benchmark_rejects_what_is_not_a_tune_run(tmp_path):
    """benchmarks.tune_selection: a missing, corrupt or foreign JSON is a one-line error."""
    from benchmarks import tune_selection

    with pytest.raises(SystemExit, match="does not exist; pass a tune run's results.json"):
        tune_selection.load_run(str(tmp_path / "none.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    with pytest.raises(SystemExit, match="is not readable JSON"):
        tune_selection.load_run(str(bad))
    bad.write_text('{"benchmark": "walk", "results": {}}')
    with pytest.raises(SystemExit, match="not a tune run's results.json with a selection \\(no disturbance"):
        tune_selection.load_run(str(bad))


def test_the_report_names_the_device_of_each_stage_when_they_differ():
    from eval.tune.report import _devices

    s = {"device": "CPU", "stage_devices": {"grid": "H200", "gradient": "H200", "selection": "H200", "held_out": "CPU"}}
    assert _devices(s) == "Devices: grid, gradient, selection on H200; held-out on CPU"
    assert _devices({"device": "CPU", "stage_devices": dict.fromkeys(s["stage_devices"], "CPU")}) == "Device: CPU"
    assert _devices({"device": "CPU"}) == "Device: CPU"  # a results.json from before stages were recorded
