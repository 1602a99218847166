"""Issue 14's sweep modes (eval/sweeps.py MODE_SPECS): RL2AC's ablations and the other laws on
the same robots and seeds, each (law, variant) in its own program, rows back in order (the
program cache itself: tests/test_programs.py).

CPU: 2 robots x 6 modes x 0.1 s with the untrained policy (four programs compile).
"""

import jax
import numpy as np
import pytest

from envs.a1 import disturbance as D
from eval import policies, programs, sweeps
from rl2ac_jax import controller as C
from rl2ac_jax import dob, integral

MODES = ("baseline", "proposed", "no_composite", "ungated", "integral", "dob")


@pytest.fixture(scope="module")
def swept(request):
    finals = {}
    real = programs.compiled

    def spy(config, batch, steps, record=None):
        program = real(config, batch, steps, record)

        def rollout_spy(policy, model, state):
            final, rec = program.rollout(policy, model, state)
            finals[config.controller] = final
            return final, rec

        return programs.Program(program.reset, rollout_spy)

    mp = pytest.MonkeyPatch()
    mp.setattr(programs, "compiled", spy)
    request.addfinalizer(mp.undo)
    cond = sweeps.Condition("lt", D.leg_torque("FR"), modes=MODES, settings=dict(C.PAPER_SETTINGS["leg_torque"]),
                            law_settings={"integral": {"ki": 50.0}, "dob": {"cutoff": 20.0}})
    policy = jax.jit(policies.untrained_policy)(jax.random.PRNGKey(0))
    groups = sweeps.run([cond], policy, num_robots=2, seconds=0.1, warmup=0.02, progress=False)
    return cond, groups, finals


def test_every_mode_gets_its_rows_in_order(swept):
    cond, groups, finals = swept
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
    cond, _, finals = swept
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
    for law in ("integral", "dob", "rl2ac_ungated"):  # every robot carries the disturbance
        np.testing.assert_array_equal(np.asarray(finals[law].info["disturbance"].joint_torque)[:, :3],
                                      np.broadcast_to(np.asarray(cond.disturbance.joint_torque)[:3], (2, 3)))


def test_unknown_mode_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"unknown mode 'pid'"):
        sweeps.rows([sweeps.Condition("x", D.none(), modes=("pid",))], 1)


def test_cli_modes_run_every_law_on_one_experiment(tmp_path, capsys):
    import json

    from eval import __main__ as cli

    argv = ["--experiment", "heavy_load", "--checkpoint", "untrained", "--num-robots", "2", "--seconds", "0.1",
            "--modes", "baseline,proposed,integral,dob", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    rows = json.loads((tmp_path / "heavy_load" / "results.json").read_text())["rows"]
    assert [r["mode"] for r in rows] == ["original", "baseline", "proposed", "integral", "dob"]
    assert all(r["num_robots"] == 2 for r in rows)
    assert list((tmp_path / "heavy_load").glob("*.png"))
    capsys.readouterr()
    assert cli.main(argv[:-4] + ["--modes", "baseline,pid", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: unknown mode 'pid'") and "\n" not in err
