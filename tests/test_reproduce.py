"""The physical-experiment analogue (``afcjax reproduce experiment``): layouts, measured v_sc, files."""
import os

import numpy as np
import pytest
import pandas as pd

from afcjax import cli
from afcjax.validation import ParameterError
from afcjax.paper import reproduce


def test_experiment_layouts_mix_both_materials_and_place_the_kappa_pothole():
    cases = reproduce.experiment_cases()
    assert len(cases) == 3
    nominal = 0.18  # m, the plan step at u_fd = 0.45 m/s
    for label, params in cases:
        k = set(np.asarray(params.terrain.unit_stiffness)[: len(reproduce.EXPERIMENT_LAYOUTS[label["run"]][0])])
        assert k == {reproduce.KAPPA_GROUNDS["PVC"][0], reproduce.KAPPA_GROUNDS["poplar board"][0]}
        width = float(params.terrain.pothole_end[0] - params.terrain.pothole_start[0])
        assert abs(width - ((1 + reproduce.KAPPA) * nominal - 0.02)) < 1e-6
        assert int(params.terrain.pothole_step[0]) == reproduce.KAPPA_STEP


def test_experiment_runs_and_v_sc_is_the_lowest_speed_of_each_cycle(tmp_path):
    walks = reproduce.reproduce_experiment(str(tmp_path), cycles=9)
    for name in ("experiment.png", "experiment_snapshots.png", "experiment.md", "experiment_walks.csv",
                 "experiment_cycles.csv"):
        assert os.path.getsize(tmp_path / name) > 0
    cycles = pd.read_csv(tmp_path / "experiment_cycles.csv")
    assert len(walks) == 3 and set(cycles.material) == {"PVC", "poplar board"}
    ok = cycles.v_sc.notna()
    assert ok.mean() > 0.9
    # the lowest speed inside a cycle is at most the speeds at its ends (sampled every 20 steps: 2 mm/s slack)
    assert np.all(cycles.v_sc[ok] <= np.minimum(cycles.u_i[ok], cycles.u_f[ok]) + 2e-3)
    assert np.all(cycles.v_sc[ok] <= cycles.u_avg[ok] + 2e-3)  # the average of a speed is not below its minimum
    done = cycles[cycles.run.isin(walks.run[walks.completed])]
    assert len(done) and np.all(done.v_sc > 0)  # a walk that walks on never stops over its foot


def test_mean_speed_is_the_com_travel_over_the_cycle_time():
    """Fig. 8's average speed: x_i + x_f of travel over each cycle's duration (cycle 0 from t = 0)."""
    u = reproduce.mean_speeds([0.08, 0.09], [0.10, 0.11], [0.3, 0.7])
    np.testing.assert_allclose(u, [0.18 / 0.3, 0.20 / 0.4])


def test_the_cage_is_an_experiment_option_only(tmp_path):
    args = cli.build_parser().parse_args(["reproduce", "fig5", "--out", str(tmp_path), "--cage"])  # not cli.main: it would choose the CPU devices
    with pytest.raises(ParameterError, match="..cage is an option of reproduce experiment"):
        args.func(args)
