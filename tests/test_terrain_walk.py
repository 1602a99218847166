"""eval/terrain_walk.py: the flight heights and the terrain pass/fail checks (no rollout)."""

import pytest

from eval import terrain_walk as tw


def test_flight_rise_is_eight_of_the_papers_steps():
    # the hardest stairs_up tile: 8 steps of 0.15 m from the 3 m platform to the 8 m tile's rim
    assert tw.flight_rise("stairs_up") == pytest.approx(8 * 0.15)
    assert tw.flight_rise("slope_up") == pytest.approx(0.4 * 2.5)  # slope 0.4 over 2.5 m
    assert tw.flight_rise("rough") == 0.0 and tw.flight_rise("stairs_down") == 0.0
    assert tw.flight_rise("stairs_up", tw.difficulty(0)) == pytest.approx(8 * 0.05)  # level 0: 5 cm steps
    assert tw.flight_rise("stairs_up", tw.difficulty(4)) == pytest.approx(8 * (0.05 + 0.1 * 4 / 9))


def test_level_names_a_row_of_the_grid():
    assert tw.difficulty(-1) == 1.0 and tw.difficulty(0) == 0.0 and tw.difficulty(9) == 1.0
    with pytest.raises(SystemExit, match="--level must be in"):
        tw.difficulty(10)


def test_checks_apply_issue_12s_bounds():
    results = {"stairs_up": {"reached_top": 0.85}, "rough": {"fall_rate": 0.06}, "flat": {"mean_vx": 0.45}}
    assert tw.checks(results) == {"stairs_up reached_top >= 0.8": True, "rough fall_rate <= 0.05": False,
                                  "flat mean_vx >= 0.45": True}
    assert tw.checks({"rough": {"fall_rate": 0.0}}) == {"rough fall_rate <= 0.05": True}


def test_unknown_condition_is_a_one_line_error():
    with pytest.raises(SystemExit, match="unknown condition.*stairs"):
        tw.evaluate(None, tw.Args(conditions=("stairs",)))


def test_experiments_on_terrain_default_to_the_rough_policy_once_shipped(tmp_path, monkeypatch):
    from eval import experiments, policies
    from rl2ac_jax import policy as policy_lib

    assert {n for n, e in experiments.REGISTRY.items() if e.terrain} == {"stairs_payload", "terrains"}
    monkeypatch.setattr(policy_lib, "ROUGH_CHECKPOINT", tmp_path / "rl2ac_a1_rough")
    assert policies.default_checkpoint(False) == (policy_lib.DEFAULT_CHECKPOINT, "")
    path, note = policies.default_checkpoint(True)  # not shipped: the flat one, and a note says so
    assert path == policy_lib.DEFAULT_CHECKPOINT and "not shipped" in note
    (tmp_path / "rl2ac_a1_rough").mkdir()
    assert policies.default_checkpoint(True) == (tmp_path / "rl2ac_a1_rough", "")
    assert policies.default_checkpoint(False)[0] == policy_lib.DEFAULT_CHECKPOINT


def test_training_physics_comes_from_the_checkpoints_config(tmp_path):
    assert tw.physics_overrides("sweep", "nowhere") == {}
    # the shipped flat policy trained at legged_gym's 5 ms x 4 with 5 solver iterations
    assert tw.physics_overrides("training", "checkpoints/rl2ac_a1") == {
        "sim_dt": 0.005, "n_substeps": 4, "solver_iterations": 5, "ls_iterations": 5}
    with pytest.raises(SystemExit, match="--physics training needs .*config.json"):
        tw.physics_overrides("training", str(tmp_path))
    (tmp_path / "config.json").write_text('{"env_config": {"sim_dt": 0.005}}')
    with pytest.raises(SystemExit, match="KeyError: 'n_substeps'"):
        tw.physics_overrides("training", str(tmp_path))
    # a run recorded with EnvConfig's groups
    (tmp_path / "config.json").write_text('{"env_config": {"law": "pd", "sim": {"dt": 0.01, "n_substeps": 2, '
                                          '"solver_iterations": 4, "ls_iterations": 6}}}')
    assert tw.physics_overrides("training", str(tmp_path)) == {
        "sim_dt": 0.01, "n_substeps": 2, "solver_iterations": 4, "ls_iterations": 6}
    with pytest.raises(SystemExit, match="--physics must be 'sweep' or 'training'"):
        tw.physics_overrides("5ms", "checkpoints/rl2ac_a1")


def test_checks_are_left_out_at_the_training_physics():
    results = {"stairs_up": {"reached_top": 0.85}}
    assert tw.checks(results, physics="training") == {}
    assert tw.checks(results, physics="sweep") == {"stairs_up reached_top >= 0.8": True}


def test_the_sweep_builds_its_envs_with_the_overrides(monkeypatch):
    from eval import programs, sweeps
    from envs.a1 import disturbance as D

    seen = []

    def eval_config(*args, **overrides):
        seen.append(overrides)
        raise RuntimeError("stop before building an env")

    monkeypatch.setattr(programs, "eval_config", eval_config)
    cond = sweeps.Condition("flat", D.none(), command=(0.5, 0.0, 0.0), modes=("original",))
    with pytest.raises(RuntimeError, match="stop before"):
        sweeps.run([cond], None, num_robots=1, seconds=1.0, env_overrides={"sim_dt": 0.005, "n_substeps": 4})
    assert seen == [{"sim_dt": 0.005, "n_substeps": 4}]
    seen.clear()
    with pytest.raises(RuntimeError, match="stop before"):
        sweeps.run([cond], None, num_robots=1, seconds=1.0)
    assert seen == [{}]


def test_solver_iterations_override_either_physics():
    assert tw.physics_overrides("sweep", "nowhere", 5) == {"solver_iterations": 5}
    assert tw.physics_overrides("training", "checkpoints/rl2ac_a1", 10)["solver_iterations"] == 10
    with pytest.raises(SystemExit, match="--solver-iterations must be >= 1"):
        tw.physics_overrides("sweep", "nowhere", -1)


def test_the_evaluation_env_converges_the_contact_solve_on_terrain():
    from eval import programs

    assert programs.eval_config("pd").sim.solver_iterations == 3  # EnvConfig's, converged on the plane
    assert programs.eval_config("pd", terrain="mixed").sim.solver_iterations == programs.TERRAIN_SOLVER_ITERATIONS == 10
    assert programs.eval_config("pd", terrain="mixed", solver_iterations=4).sim.solver_iterations == 4
