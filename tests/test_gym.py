"""cyberfree.gym (docs/rl.md): the environments pass Gymnasium's checker, replay a design's
table to the returns of its score (quiet and noisy, paper cell and Janus, single and vector),
``design learn`` end to end (its bad invocations: tests/test_bad_input.py), and bad input
from Python."""

from __future__ import annotations

import json
import warnings

import gymnasium
import numpy as np
import pytest
from click.testing import CliRunner
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import cyberfree as cf
from cyberfree.cli import main
from cyberfree.gym import ENV_ID, CellEnv, CellVectorEnv, GymInputError, cell_world
from cyberfree.metrics import evaluate
from cyberfree.noise import with_noise
from cyberfree.robust import built_policy
from cyberfree.sensors import SensorError, sensed_regions

N = 24  # starts of a replay: one partial block of lanes
SEED = 3


@pytest.fixture(scope="module")
def worlds():
    """paper and Janus scenarios, quiet and noisy (diffusion, receptor noise, a broken
    actuator for the paper cell)."""
    paper, janus = cf.paper_scenario(), cf.load_scenario("janus")
    return {("paper", False): paper,
            ("paper", True): with_noise(paper, diffusion=0.01, sensor=0.2, fail=[3], seed=5),
            ("janus", False): janus,
            ("janus", True): with_noise(janus, diffusion=0.002, sensor=0.3, seed=5)}


@pytest.mark.parametrize("kind", ["paper", "janus"])
@pytest.mark.parametrize("design", [{}, {"sensors": "low"},
                                    {"sensors": "1/2,1/3", "actuators": "1",
                                     "observation": "bits"}])
def test_the_single_cell_passes_gymnasium_s_checker(kind, design):
    env = gymnasium.make(ENV_ID, scenario=kind, **design)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*A Box observation space (min|max)imum value")
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    if design:
        assert info["region_codes"][-1] == -1  # index R: a code outside the regions
    assert env.action_space.n == (2 if "actuators" in design else env.unwrapped.world.scenario
                                  .n_modes)


def _table(scn, sensors):
    """A design: each region a mode, built as its hardware (every code's mode)."""
    codes = sensed_regions(scn, sensors).codes
    table = {int(c): int(k % scn.n_modes) for k, c in enumerate(codes)}
    policy, _ = built_policy(scn, sensors, table)
    return policy


@pytest.mark.parametrize("noisy", [False, True], ids=["quiet", "noisy"])
@pytest.mark.parametrize("kind", ["paper", "janus"])
def test_replaying_a_design_gives_the_returns_of_its_score(worlds, kind, noisy):
    scn = worlds[kind, noisy]
    sensors = cf.parse_sensors("low", scn)
    policy = _table(scn, sensors)
    mode_of = np.zeros(1 << len(sensors), np.int64)
    for code, mode in policy.table.items():
        mode_of[code] = mode
    ev = evaluate(scn, policy, reference=None, n=N, seed=SEED)
    # the vector environment: seeded as evaluate seeds its starts, bits observed
    venv = CellVectorEnv(N, scn, "low", observation="bits")
    obs, _ = venv.reset(seed=SEED)
    total = np.zeros(N)
    for _ in range(scn.steps):
        codes = (obs.astype(np.int64) << np.arange(len(sensors))).sum(axis=1)
        obs, reward, term, trunc, _ = venv.step(mode_of[codes])
        total += reward
    assert trunc.all() and not term.any()
    np.testing.assert_allclose(-total, ev.costs, rtol=1e-12)
    assert np.ptp(ev.costs) > 0
    # the single cell: region observations, start i drawing noise as index i
    env = CellEnv(scn, "low")
    starts = cf.initial_conditions(scn, N, SEED)
    for i in (0, N - 1):
        obs, info = env.reset(options={"start": starts[i], "noise_index": i})
        region_codes, ret, done = info["region_codes"], 0.0, False
        while not done:
            code = region_codes[obs] if obs < len(region_codes) - 1 else info["code"]
            assert code == info["code"]
            obs, reward, _, done, info = env.step(int(mode_of[code]))
            ret += reward
        assert ret == pytest.approx(-ev.costs[i], rel=1e-12)


def test_the_ideal_baseline_observes_the_state_and_vector_autoreset_is_next_step(worlds):
    scn = worlds["janus", True]
    venv = CellVectorEnv(3, scn)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=2, options={"start": cf.initial_conditions(scn, 3, 9)})
    np.testing.assert_array_equal(obs, cf.initial_conditions(scn, 3, 9))
    for _ in range(scn.steps):
        obs, reward, _, trunc, _ = venv.step(np.ones(3, np.int64))
    assert trunc.all()
    obs, reward, _, trunc, info = venv.step(np.ones(3, np.int64))  # the reset step
    assert not trunc.any() and (reward == 0).all() and (info["step"] == 0).all()
    same = CellVectorEnv(3, scn, autoreset_mode="SameStep")
    same.reset(seed=2)
    for _ in range(scn.steps):
        obs, _, _, trunc, info = same.step(np.zeros(3, np.int64))
    assert trunc.all() and info["_final_obs"].all() and (info["step"] == 0).all()
    assert not np.array_equal(obs, info["final_obs"])


def test_design_learn_end_to_end(tmp_path, worlds):
    small = worlds["paper", False].with_changes(montecarlo={"n_eval": 50})
    (tmp_path / "small.toml").write_text(small.to_toml())
    out = tmp_path / "learned"
    args = ["design", "learn", "--sensors", "low", "--actuators", "1,2,3", "--episodes", "30",
            "--seed", "4", "--scenario", str(tmp_path / "small.toml"), "--out", str(out),
            "--json"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["sensors"] == ["1/2", "1/5"] and data["episodes"] == data["rollouts"] == 30
    assert set(map(int, data["table"].values())) <= {0, 1, 2, 3}
    assert (out / "design.json").is_file() and (out / "learning.json").is_file()
    again = CliRunner().invoke(main, args[:-3] + ["--json"])
    assert json.loads(again.output)["table"] == data["table"]  # seeded: the same table
    scored = CliRunner().invoke(main, ["score", str(out / "design.json"), "--scenario",
                                       str(tmp_path / "small.toml"), "--json"])
    assert scored.exit_code == 0, scored.output
    assert json.loads(scored.output)["mean_cost"] == pytest.approx(data["mean_cost"])


def test_bad_input_in_python():
    with pytest.raises(GymInputError, match="observation must be one of regions, bits"):
        cell_world("paper", "low", observation="pixels")
    with pytest.raises(GymInputError, match="memory designs|not yet available"):
        CellEnv("paper", "low", memory_bits=1)
    with pytest.raises(SensorError, match="source"):
        CellEnv("paper", "1/9")
    env = CellEnv("paper", "low")
    with pytest.raises(GymInputError, match="start"):
        env.reset(options={"start": [1.0, 2.0]})


def test_stable_baselines3_trains_on_the_vector_environment():
    """The ``rl`` extra (PyTorch): skipped where it is not installed."""
    sb3 = pytest.importorskip("stable_baselines3")
    from cyberfree.gym import sb3_vec_env

    scn = cf.paper_scenario().with_changes(dynamics={"tf": 0.2})  # 10-step episodes
    env = sb3_vec_env(CellVectorEnv(4, scn, "low"))
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (4,)
    finished = []
    for _ in range(10):
        obs, rewards, dones, infos = env.step(np.zeros(4, np.int64))
        finished += [i for i in infos if "terminal_observation" in i]
    assert dones.all() and len(finished) == 4 and finished[0]["TimeLimit.truncated"]
    model = sb3.PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0,
                    device="cpu")
    model.learn(total_timesteps=64)
