"""A grid condition (eval/grid_axes.py): its points in itertools.product's order with their
settings and names, its metrics with the grid's axes (grid_metrics, by hand on made-up groups),
and a new axis in one line giving the metrics one more axis and the reports one more coordinate.
No simulation (a grid condition's run: tests/test_sweep_modes.py)."""

import numpy as np
import pytest

from eval import conditions, grid_axes, grids, sweeps
from made_up_groups import made_up_group, made_up_groups


def _cond(name="d", **kw):
    return sweeps.Condition(name, conditions.disturbance("payload_10kg"), **kw)


def test_points_span_the_grid_first_axis_slowest_each_with_its_settings():
    plain = _cond()
    assert grid_axes.points(plain) == [(plain, ())]  # no grid: the condition itself
    s = dict(kappa=1.2, lambda0=3.0, k0=20.0)
    cond = _cond(settings=s, grid={"k0": (5.0, 200.0), "start": ("slow", "fast")}, modes=("proposed",))
    pts = grid_axes.points(cond)
    assert [i for _, i in pts] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert [p.name for p, _ in pts] == ["d|k05.0|slow", "d|k05.0|fast", "d|k0200.0|slow", "d|k0200.0|fast"]
    # "start" sets Γ0 from the point's k0 (Γ0 = 1, or FAST_START k0), on top of the condition's settings
    assert [p.settings for p, _ in pts] == [{**s, "k0": k0, "gamma0": g0} for k0, g0 in
                                            ((5.0, 1.0), (5.0, 0.98 * 5.0), (200.0, 1.0), (200.0, 0.98 * 200.0))]
    for p, _ in pts:
        assert p.grid == {} and p.modes == cond.modes and p.disturbance is cond.disturbance
        assert grid_axes.points(p) == [(p, ())]  # a point spans nothing more
    assert s == dict(kappa=1.2, lambda0=3.0, k0=20.0)  # the condition's settings untouched
    # "start" without a k0 axis: the condition's k0
    (fast, _), = grid_axes.points(_cond(settings=s, grid={"start": ("fast",)}))
    assert fast.settings == {**s, "gamma0": 0.98 * 20.0} and fast.name == "d|fast"


def test_a_law_axis_sets_that_laws_settings_and_leads_the_name():
    cond = _cond(grid={"law": ("integral",), "ki": (25.0, 50.0), "tau_i_max": (5.0,)}, modes=("integral",),
                 law_settings={"dob": {"cutoff": 20.0}})
    pts = grid_axes.points(cond)
    assert [p.name for p, _ in pts] == ["d|integral|ki25.0|t5.0", "d|integral|ki50.0|t5.0"]
    assert [i for _, i in pts] == [(0, 0, 0), (0, 1, 0)]
    for (p, _), ki in zip(pts, (25.0, 50.0)):
        assert p.law_settings == {"dob": {"cutoff": 20.0}, "integral": {"ki": ki, "tau_i_max": 5.0}}
        assert p.settings == cond.settings  # RL2AC's untouched
        assert sweeps.mode_settings(p, "integral") == {"ki": ki, "tau_i_max": 5.0}
        assert conditions.GridPoint.of(p.name).law == "integral"


def test_grid_metrics_by_hand():
    """A 3 x 2 grid (κ × λ0) of 2 robots a point: robot errors 0.01 (i + 10 j) and that + 0.01 at
    point (i, j), robot 0 falls where i = 2; one point did not run. Among other groups (PD, another
    grid, another mode of the same grid) grid_metrics takes this grid's in its mode only."""
    grid = {"kappa": (0.0, 1.2, 4.5), "lambda0": (1.0, 3.0)}
    cond = _cond(settings={}, grid=grid, modes=("proposed", "no_composite"))
    other = _cond("e", settings={}, grid=grid, modes=("proposed",))
    groups = [made_up_group(_cond("d|pd"), "baseline", [0.9, 0.9])]
    for p, (i, j) in grid_axes.points(cond):
        if (i, j) == (1, 1):
            continue  # did not run
        e = 0.01 * (i + 10 * j)
        groups.append(made_up_group(p, "proposed", [e, e + 0.01], fell=[i == 2, 0], grid_condition=cond,
                                    grid_index=(i, j)))
        groups.append(made_up_group(p, "no_composite", [7.0, 7.0], grid_condition=cond, grid_index=(i, j)))
    groups += [made_up_group(p, "proposed", [5.0, 5.0], grid_condition=other, grid_index=i)
               for p, i in grid_axes.points(other)]

    te, axes = grid_axes.grid_metrics(groups, "d", "proposed", "tracking_error")
    assert axes == grid and te.shape == (3, 2)
    want = np.array([[0.005, 0.105], [0.015, np.nan], [0.025, 0.125]])
    np.testing.assert_allclose(te, want, rtol=1e-12)
    fall, _ = grid_axes.grid_metrics(groups, "d", "proposed", "fall_rate")
    np.testing.assert_array_equal(fall, [[0.0, 0.0], [0.0, np.nan], [0.5, 0.5]])
    vx, _ = grid_axes.grid_metrics(groups, "d", "proposed", "mean_vx")
    np.testing.assert_allclose(vx, 0.5 - want, rtol=1e-12)
    np.testing.assert_array_equal(grid_axes.grid_metrics(groups, "d", "no_composite", "tracking_error")[0],
                                  [[7.0, 7.0], [7.0, np.nan], [7.0, 7.0]])
    np.testing.assert_array_equal(grid_axes.grid_metrics(groups, "e", "proposed", "tracking_error")[0], 5.0)
    # each value is its point's results.json row's, bit for bit
    cells, _ = grid_axes.grid_groups(groups, "d", "proposed")
    assert cells[1, 1] is None
    for index, g in np.ndenumerate(cells):
        if g is not None:
            row = sweeps.summary_row(g)
            assert (te[index], fall[index], vx[index]) == (row["tracking_error"], row["fall_rate"], row["mean_vx"])
            assert g.condition.settings == {"kappa": grid["kappa"][index[0]], "lambda0": grid["lambda0"][index[1]]}
    with pytest.raises(KeyError, match="no grid condition 'd|pd'"):
        grid_axes.grid_metrics(groups, "d|pd", "baseline", "tracking_error")  # not a grid
    with pytest.raises(KeyError, match="'d' ran mode 'dob'"):
        grid_axes.grid_metrics(groups, "d", "dob", "tracking_error")
    twin = _cond(settings={}, grid={"kappa": (0.0,)}, modes=("proposed",))  # another grid of the same name
    with pytest.raises(ValueError, match="two grid conditions named 'd'"):
        grid_axes.grid_metrics(groups + [made_up_group(twin, "proposed", [0.1], grid_condition=twin, grid_index=(0,))],
                               "d", "proposed", "tracking_error")


@pytest.mark.parametrize("study, grid, report, heatmap, setting", [
    (grids.leakage_sweep, "LEAK_GRID", grids._report_leakage, "tracking_error_l3_k0_20_k_hat_max60.png", "k_hat_max "),
    (grids.gain_sweep, "GAIN_GRID", grids._report_gains, "tracking_error_k0_200_fast_k_hat_max60.png", "k_hat_max = "),
])
def test_a_new_grid_axis_is_one_line_and_the_metrics_gain_its_axis(study, grid, report, heatmap, setting, monkeypatch,
                                                                    tmp_path):
    """One more entry in a study's grid dict (K̂'s bound): every disturbance's metrics gain that axis
    (last, its values the entry's), each point's robots ran with its value and the other axes'
    values at their place, and the report draws a heatmap per value and names it in the best setting."""
    before = dict(getattr(grids, grid))
    monkeypatch.setattr(grids, grid, {**before, "k_hat_max": (30.0, 60.0)})  # the one line
    conds = study()
    groups = made_up_groups(conds, seed=3)
    for c in (c for c in conds if c.grid):
        te, axes = grid_axes.grid_metrics(groups, c.name, "proposed", "tracking_error")
        assert list(axes) == list(before) + ["k_hat_max"] and axes["k_hat_max"] == (30.0, 60.0)
        assert te.shape == tuple(len(v) for v in before.values()) + (2,) and np.isfinite(te).all()
        cells, _ = grid_axes.grid_groups(groups, c.name, "proposed")
        for index, g in np.ndenumerate(cells):
            s = sweeps.mode_settings(g.condition, "proposed")
            assert s["k_hat_max"] == (30.0, 60.0)[index[-1]] and s["kappa"] == before["kappa"][index[0]]
            assert s["lambda0"] == before["lambda0"][index[1]] and s["k0"] == before["k0"][index[2]]
            assert te[index] == sweeps.summary_row(g)["tracking_error"]
    text = "\n".join(report(groups, [sweeps.summary_row(g) for g in groups], tmp_path))
    assert (tmp_path / heatmap).exists() and (tmp_path / heatmap.replace("60", "30")).exists()
    assert setting in text
