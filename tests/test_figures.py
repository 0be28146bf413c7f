"""Shared figures are drawn from results and written as PNG and SVG."""

import numpy as np

import cyberfree as cf
from cyberfree.figures import plot_fsm, plot_policy_map, plot_trajectories, save_figure


def test_common_figures_are_written(tmp_path, scn):
    small = scn.with_changes(montecarlo={"n_eval": 30})
    pol = cf.RasterPolicy(np.array([[1, 2], [3, 4], [5, 6]]), scn.bounds)
    ev = cf.evaluate(small, pol, reference=None)
    for name, fig in {
        "map": plot_policy_map(scn, pol, title="map"),
        "fsm": plot_fsm(scn, pol, ev.states, title="fsm"),
        "traj": plot_trajectories(scn, ev.states, title="traj"),
    }.items():
        paths = save_figure(fig, tmp_path / name)
        assert [p.suffix for p in paths] == [".png", ".svg"]
        assert all(p.stat().st_size > 1000 for p in paths)
        assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))
