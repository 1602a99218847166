"""studies/fall_anatomy.py's analysis on hand-built records: which rule ended each robot, and
whether a robot that the height rule ended walks on low."""

import numpy as np

from studies.fall_anatomy import analyse

DT = 0.02


def _records(T=100):
    """Three robots: 0 walks at 0.28 m; 1 sinks below the height rule at step 60 and walks on at
    0.10 m and 0.4 m/s; 2 touches the ground with its trunk at step 30 and stops."""
    R = 3
    rec = {k: np.zeros((T, R)) for k in ("alive", "vx", "trunk_height", "height", "tilt", "trunk_contact")}
    rec["tau"] = np.full((T, R, 12), 5.0)
    rec["vx"][:] = 0.5
    rec["trunk_height"][:] = 0.28
    rec["alive"][:] = 1.0
    rec["alive"][60:, 1] = 0.0
    rec["height"][60:, 1] = 1.0
    rec["trunk_height"][60:, 1] = 0.10
    rec["vx"][60:, 1] = 0.4
    rec["alive"][30:, 2] = 0.0
    rec["trunk_contact"][30:, 2] = 1.0
    rec["height"][35:, 2] = 1.0
    rec["vx"][30:, 2] = 0.0
    rec["tau"][:, 0, 2] = 33.5  # robot 0's FR calf at the limit all the time
    return rec


def test_rules_down_and_walking_low_are_told_apart():
    out = analyse(_records(), DT, warmup=0.2)
    assert out["fall_rate"] == round(2 / 3, 4)
    assert out["first_rule"] == {"height": 1, "tilt": 0, "trunk_contact": 1}
    assert (out["down"], out["low_only"]) == (1, 1)
    assert out["low_only_height_after_fall_p5_50_95"][1] == 0.10
    assert out["low_only_vx_after_fall"] == 0.4
    assert out["height_walking_p5_50_95"][1] == 0.28
    assert out["time_to_fall_s"] == round((60 + 30) / 2 * DT, 3)
    # the sweeps' v_x (fallen = 0) against all simulated robots and the robots never down
    assert out["vx_fallen_as_zero"] < out["vx_all_simulated"] < out["vx_not_down"]
    assert out["torque"]["calf_at_limit"] > 0 and out["torque"]["thigh_at_limit"] == 0
