"""benchmarks/terrain_walk.py: the flight heights and issue 12's pass/fail checks (no rollout)."""

import pytest

from benchmarks import terrain_walk as tw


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
