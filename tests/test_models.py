"""The cell-model protocol (docs/models.md §1-§2): the point cell's two insertion gradients
agree; how a scenario names a model; its errors; the cache of generated kernels (the point
cell's numbers themselves are pinned in tests/test_kernel_pins.py)."""

import json
import os
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

import cyberfree as cf
from cyberfree import models
from cyberfree.bench import benchmark_policy
from cyberfree.models.generate import kernels_for
from cyberfree.policies import FixedMode

PAPER_FINGERPRINT = "8133802142b63531"  # as tests/test_scenario_base.py pins it


def test_jacobian_gradient_is_the_exact_one_where_no_speed_clips(scn):
    """The insertion gradient through the point cell's Jacobian (the adjoint of one inserted
    step) equals its exact adjoint (the derivative in the inserted duration) wherever no
    inserted step reaches the speed limit."""
    rng = np.random.default_rng(4)
    states = cf.initial_conditions(scn, 400, 1)
    states[:, 2:] = rng.uniform(-0.1, 0.1, (400, 2))
    far = np.hypot(*(states[:, None, :2] - scn.source_xy[None]).transpose(2, 0, 1)).min(1)
    states = states[far > 0.35]  # dt / r² < 0.17: |v + dt·a| stays below vmax = 0.4
    assert len(states) > 200
    for nominal in (FixedMode(0), benchmark_policy(scn)):
        for terminal in (False, True):
            exact = cf.mode_insertion_gradient(scn, states, nominal, terminal=terminal)
            jac = cf.mode_insertion_gradient(scn, states, nominal, terminal=terminal,
                                             method="jacobian")
            np.testing.assert_allclose(jac, exact, rtol=1e-9, atol=1e-12)
            assert np.abs(exact).max() > 0.01


# --- how a scenario names its model ----------------------------------------------------------

def _scenario(tmp_path, text, name="cell.toml"):
    path = tmp_path / name
    path.write_text(text)
    return cf.load_scenario(path)


def test_point_kind_named_keeps_the_paper_fingerprint(tmp_path):
    scn = _scenario(tmp_path, 'base = "paper"\nname = "paper"\n[model]\nkind = "point"\n')
    assert type(scn.cell_model) is models.PointCell
    assert scn.fingerprint == PAPER_FINGERPRINT
    assert cf.load_scenario("janus").fingerprint != PAPER_FINGERPRINT


def test_janus_scenario_is_the_janus_cell():
    scn = cf.load_scenario("janus")
    cell = scn.cell_model
    assert isinstance(cell, models.JanusSwimmer) and cell.dim == 3 and scn.n_modes == 4
    assert cell.mode_names(scn) == ("σ0", "run", "left", "right")
    assert cell.actuator_labels(scn) == ("propulsion", "torque")
    assert scn.n_sources == 6  # the sources the comparators read are not its modes


JANUS_HEAD = 'base = "janus"\nname = "j"\n'


@pytest.mark.parametrize("text, fragment", [
    ('base = "paper"\n[model]\nkind = "amoeba"\n',
     "model.kind 'amoeba' is unknown; use one of point, janus"),
    ('base = "paper"\n[model]\nkind = "no_such_module_xyz:Cell"\n',
     "model.kind 'no_such_module_xyz:Cell' cannot be loaded"),
    ('base = "paper"\n[model]\nkind = "collections:OrderedDict"\n',
     "model.kind 'collections:OrderedDict' is not a CellModel subclass"),
    ('base = "paper"\n[model]\nkind = "point"\nv0 = 1.0\n',
     "model.v0: unknown parameter of the point cell"),
    (JANUS_HEAD + "[model]\nv0 = -1.0\n", "model.v0: Input should be greater than 0"),
    (JANUS_HEAD + '[model]\nomega0 = "fast"\n', "model.omega0: Input should be a valid number"),
    (JANUS_HEAD + "[model]\nspin = 2.0\n", "model.spin: unknown parameter of the janus cell"),
    (JANUS_HEAD + "[goal]\nstate = [1.0, 1.0, 0.0, 0.0]\n",
     "goal.state: must give the 3 coordinates of the janus cell's state (x, y, theta); got 4"),
    (JANUS_HEAD + "[cost]\nQ = [10.0, 10.0, 0.0, 0.0]\n",
     "cost.Q: must be a length-3 diagonal or a 3x3 matrix (the janus cell's state x, y, "
     "theta); got shape (4,)"),
    ('base = "paper"\n[cost]\nP1 = [10.0, 10.0, 0.0]\n',
     "cost.P1: must be a length-4 diagonal or a 4x4 matrix (the point cell's state"),
    ('base = "paper"\n[noise]\nrotation = 0.1\n',
     "noise.rotation: the point cell has no heading to turn"),
])
def test_bad_model_tables_are_one_line_errors(tmp_path, text, fragment):
    with pytest.raises(cf.ScenarioError) as err:
        _scenario(tmp_path, text)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("scenario cell.toml: ")
    assert fragment in message


SPINNER = '''
from cyberfree.models.janus import JanusSwimmer


class Spinner(JanusSwimmer):
    """A Janus swimmer that only turns in place or runs."""

    kind = "spinner"

    def mode_rows(self, scn):
        import numpy as np
        return np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])

    def mode_names(self, scn):
        return ("σ0", "run", "spin")
'''


@pytest.fixture
def spinner_module(tmp_path, monkeypatch):
    (tmp_path / "spinner_cells.py").write_text(SPINNER)
    monkeypatch.syspath_prepend(str(tmp_path))
    models.model_class.cache_clear()
    yield "spinner_cells"
    models.model_class.cache_clear()
    sys.modules.pop("spinner_cells", None)


def test_module_colon_class_loads_a_class(tmp_path, spinner_module):
    scn = _scenario(tmp_path, JANUS_HEAD + f'[model]\nkind = "{spinner_module}:Spinner"\n'
                    "v0 = 0.2\n")
    cell = scn.cell_model
    assert type(cell).__name__ == "Spinner" and cell.params.v0 == 0.2
    assert scn.n_modes == 3 and cell.mode_names(scn)[2] == "spin"


def test_a_registered_entry_point_is_found(tmp_path, spinner_module, monkeypatch):
    group = models.ENTRY_POINT_GROUP
    found = [EntryPoint("spinner", f"{spinner_module}:Spinner", group),
             EntryPoint("broken", "collections:OrderedDict", group),
             EntryPoint("other", "os:path", "some.other.group")]

    def fake_entry_points(*, group):
        return [ep for ep in found if ep.group == group]

    monkeypatch.setattr(models, "entry_points", fake_entry_points)
    assert models.model_names() == ("point", "janus", "broken", "spinner")
    scn = _scenario(tmp_path, JANUS_HEAD + '[model]\nkind = "spinner"\n')
    assert type(scn.cell_model).__name__ == "Spinner" and scn.n_modes == 3
    with pytest.raises(cf.ScenarioError, match="model.kind 'broken' is not a CellModel"):
        _scenario(tmp_path, JANUS_HEAD + '[model]\nkind = "broken"\n')
    with pytest.raises(cf.ScenarioError, match="use one of point, janus, broken, spinner "):
        _scenario(tmp_path, JANUS_HEAD + '[model]\nkind = "other"\n')


# --- the cache of generated kernels ----------------------------------------------------------

PROBE = """
import json, numpy as np
from cyberfree.models import JanusSwimmer
from cyberfree.models.generate import kernels_for
gk = kernels_for(JanusSwimmer, 3, 2, 6, 6)
states = np.array([[1.0, 1.0, 0.3], [2.9, 4.9, 3.0], [2.0, 3.0, 1.5]])
src = np.array([[1.0, 5.0], [3.0, 5.0], [1.0, 3.0], [3.0, 3.0], [1.0, 1.0], [3.0, 1.0]])
codes = gk.state_codes(states, np.array([0.02, 0.4, 1.5707963267948966, 0.0, 0.0, 0.9]),
                       src, 1e-6, np.array([[0, 1], [4, 1]], np.int64))
st = gk.state_codes.loop.stats
print(json.dumps({"file": gk.__file__, "codes": codes.tolist(),
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
"""


def test_a_built_in_model_s_kernels_are_written_once_and_reused(tmp_path):
    """The generated file is written into CYBERFREE_CACHE once; a second process finds it
    unchanged and loads the compiled function numba cached beside it (no compilation)."""
    env = {**os.environ, "CYBERFREE_CACHE": str(tmp_path)}

    def probe():
        out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                             text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first = probe()
    path = tmp_path / "kernels" / os.path.basename(first["file"])
    assert path.parent.samefile(os.path.dirname(first["file"]))
    assert path.name.startswith("cell_janus_") and path.read_text().count(
        "cyberfree.models.janus:JanusSwimmer") == 1
    assert first["misses"] == 1 and first["hits"] == 0
    written = path.stat().st_mtime_ns
    compiled = {p.name: p.stat().st_mtime_ns for p in (path.parent / "__pycache__").iterdir()}
    assert any(".nbc" in name for name in compiled)
    second = probe()
    assert second["file"] == first["file"] and second["codes"] == first["codes"] == [2, 0, 0]
    assert second["hits"] == 1 and second["misses"] == 0
    assert path.stat().st_mtime_ns == written
    assert {p.name: p.stat().st_mtime_ns
            for p in (path.parent / "__pycache__").iterdir()} == compiled
    assert list(path.parent.glob("cell_*.py")) == [path]


def test_kernels_are_generated_once_per_model_and_shape():
    janus = kernels_for(models.JanusSwimmer, 3, 2, 6, 6)
    assert kernels_for(models.JanusSwimmer, 3, 2, 6, 6) is janus
    assert kernels_for(models.PointCell, 4, 3, 6, 4) is not janus
    assert "model_step(" in Path(janus.__file__).read_text()
    # a cell of fewer sources than six runs the six-source loops: nothing new to compile
    for few in (1, 2, 4):
        assert kernels_for(models.JanusSwimmer, 3, 2, few, 6) is janus


def test_a_compiled_loop_is_compiled_once_whatever_the_seed_and_the_thread_count():
    """An entry types what it passes its loop the same way every call: a noise key past 2^63
    (a uint64 where a Python int would be an int64 below it) or one thread instead of two
    compiles nothing again, and gives the same numbers."""
    import numba

    from cyberfree.bench import benchmark_policy
    from cyberfree.noise import with_noise
    from cyberfree.simulate import model_kernels

    scn = cf.paper_scenario()
    pol = benchmark_policy(scn)
    starts = cf.initial_conditions(scn, 130, 3)
    keys = {}
    for seed in range(6):  # seed keys on both sides of 2^63
        noisy = with_noise(scn, diffusion=0.01, seed=seed)
        keys[seed] = cf.rollout(noisy, pol, starts, steps=20).cost
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = cf.rollout(with_noise(scn, diffusion=0.01, seed=0), pol, starts, steps=20).cost
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(one, keys[0])
    assert len({c.tobytes() for c in keys.values()}) == 6
    loop = model_kernels(scn, 3).rollout_raster_noisy.loop
    assert len(loop.signatures) == 1, loop.signatures


class _OldProtocol(models.JanusSwimmer):
    """A model written before steps were scalar: it wrote the next state into ``out``."""

    kind = "old"

    @staticmethod
    def step(s, row, par, z, out):  # pragma: no cover - refused before any call
        out[:] = s


def test_a_model_written_to_the_old_protocol_gets_one_error_naming_the_change():
    from cyberfree.models import ModelError

    with pytest.raises(ModelError, match=r"_OldProtocol.step takes \(s, row, par, z, out\) "
                                         r"\(the protocol before scalar steps"):
        kernels_for(_OldProtocol, 3, 2, 6, 6)


def test_every_public_name_of_the_models_package_is_on_its_api_page():
    from pathlib import Path

    page = (Path(__file__).resolve().parent.parent / "docs" / "api" / "models.md").read_text()
    documented = {line.split()[1].rsplit(".", 1)[-1] for line in page.splitlines()
                  if line.startswith("::: ")}
    assert set(models.__all__) <= documented, set(models.__all__) - documented


def test_bench_measures_the_janus_swimmer():
    from cyberfree.bench import bench_janus

    janus = cf.load_scenario("janus")
    raster = benchmark_policy(janus).modes
    assert raster.max() == janus.n_modes - 1 and raster.min() == 0
    seconds, quiet, steps = bench_janus(500, repeats=1)
    assert seconds > 0 and quiet > 0 and steps == janus.steps
    # the paper's benchmark raster is unchanged: its modes mod 7, as pinned before
    assert benchmark_policy(cf.paper_scenario()).modes.max() == 6


def test_a_scenario_without_cost_takes_its_cell_s_weights():
    """No [cost] table: Q and P1 are the cell model's default weights (position only for
    the Janus swimmer); a written table is kept as written."""
    from cyberfree.scenario import Scenario, resolve_scenario

    data = resolve_scenario("janus")
    written = Scenario.model_validate(data)
    assert written.cost.Q == [10.0, 10.0, 0.0]
    data.pop("cost")
    scn = Scenario.model_validate(data)
    np.testing.assert_array_equal(np.diag(scn.Q), scn.cell_model.default_weights())
    np.testing.assert_array_equal(scn.P1, scn.Q)
    data["model"] = {"kind": "nope"}
    with pytest.raises(ValueError, match="model.kind 'nope' is unknown"):
        Scenario.model_validate(data)


def test_a_model_drawing_more_normals_than_the_kernels_hold_is_refused():
    from cyberfree.models import JanusSwimmer, ModelError

    class Greedy(JanusSwimmer):
        n_noise = 9

    with pytest.raises(ModelError, match=r"n_noise must be in 0\.\.8"):
        kernels_for(Greedy, 3, 2, 6, 6)
