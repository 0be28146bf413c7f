"""The example scripts run and say what the README says of them."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_janus_trajectories_figure(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "janus_trajectories", ROOT / "examples" / "janus_trajectories.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "janus.png"
    costs = module.main(out)
    assert out.stat().st_size > 10_000
    sigma0, run, mpc, design = costs.values()
    # the sensed design steers: well below standing still and running, above the ideal
    assert mpc < design < 0.8 * min(sigma0, run)
