"""Every kernel entry on the paper's cell, pinned by a hash of its outputs.

The digests were computed with the hand-tuned kernels the paper's reproduction was made
with; whatever produces these numbers later (a generated loop, another block layout) must
give them to the last bit. Each case goes through the public layer (``rollout``, the MIG,
the sweep's table scoring), so a change of kernel signatures does not touch the pins.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import cyberfree as cf
from cyberfree.bench import benchmark_policy, benchmark_region_policy
from cyberfree.noise import with_noise
from cyberfree.sensors import parse_sensors
from cyberfree.simulate import rollout_with


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _res(res) -> tuple:
    out = [res.cost, res.final, res.steps_taken]
    for extra in (res.histogram, res.states, res.actuators):
        if extra is not None:
            out.append(extra)
    return tuple(out)


#: the three noisy worlds every case also runs in: diffusion, receptor noise, a broken source
WORLDS = {
    "quiet": {},
    "diffusion": {"diffusion": 0.01},
    "receptor": {"diffusion": 0.01, "sensor": 0.2},
    "broken": {"fail": [3]},
}


def _world(scn, name):
    return scn if not WORLDS[name] else with_noise(scn, **WORLDS[name])


def _starts(scn, n=150, seed=5):
    """Starts with random velocities: two full blocks of 64 lanes and a partial one."""
    s = cf.initial_conditions(scn, n, seed)
    s[:, 2:] = np.random.default_rng(seed).uniform(-0.3, 0.3, (n, 2))
    return s


def _region(scn):
    return benchmark_region_policy(scn)


def _case_raster(scn):
    return _res(cf.rollout(scn, benchmark_policy(scn), _starts(scn)))


def _case_region(scn):
    return _res(cf.rollout(scn, _region(scn), _starts(scn)))


def _case_fixed(scn):
    return _res(cf.rollout(scn, cf.FixedMode(4), _starts(scn)))


def _case_record(scn):
    return _res(cf.rollout(scn, _region(scn), _starts(scn, 70), steps=60, record=True,
                           histogram=(40, 60)))


def _case_raster_record(scn):
    return _res(cf.rollout(scn, benchmark_policy(scn), _starts(scn, 70), steps=60,
                           record=True, histogram=(20, 30)))


def _case_hold(scn):
    n = 150
    hold = (np.arange(n) % scn.n_modes).astype(np.int32)
    return _res(rollout_with(scn, _region(scn), _starts(scn, n), steps=40, hold=hold,
                             n_hold=5))


def _goal_modes_inside(scn, policy, sensors):
    """Goal mode, each trajectory with its own mode inside its region of ``sensors``."""
    n = 150
    sens = parse_sensors(sensors, scn)
    starts = _starts(scn, n)
    codes = cf.sensors.region_codes(starts[:, :2], scn, sens)
    modes = (np.arange(n) % scn.n_modes).astype(np.int64)
    return _res(rollout_with(scn, policy, starts, steps=300, goal_delta=0.1, penalty=100.0,
                             inside=(sens, codes, modes)))


def _case_goal_override(scn):
    """Algorithm 2's inner loop: goal mode, each trajectory with its own region override."""
    return _goal_modes_inside(scn, benchmark_policy(scn), "medium")


def _case_goal_locations(scn):
    """Sensing first's inner loop: goal mode, each trajectory driven to its own source
    location while in its region, with rows that share their noise two by two."""
    n = 150
    sens = parse_sensors("low", scn)
    starts = _starts(scn, n)
    codes = cf.sensors.region_codes(starts[:, :2], scn, sens)
    places = np.random.default_rng(8).uniform(0.5, 3.5, (n, 2))
    return _res(rollout_with(scn, benchmark_policy(scn), starts, steps=300, goal_delta=0.1,
                             penalty=100.0, inside=(sens, codes, places),
                             noise_index=np.arange(n) // 2))


def _case_region_inside(scn):
    """Sensing first's search: a region policy whose own regions take per-trajectory source
    locations (the inside sensors are the policy's), fixed horizon, recorded."""
    n = 150
    pol = _region(scn)
    starts = _starts(scn, n)
    codes = cf.sensors.region_codes(starts[:, :2], scn, pol.sensors)
    places = np.random.default_rng(9).uniform(0.5, 3.5, (n, 2))
    return _res(rollout_with(scn, pol, starts, steps=80, record=True,
                             inside=(pol.sensors, codes, places)))


def _case_region_inside_other(scn):
    """A region policy overridden inside the regions of other sensors, in goal mode."""
    return _goal_modes_inside(scn, _region(scn), "low")


def _case_goal_region(scn):
    return _res(rollout_with(scn, _region(scn), _starts(scn), steps=300, goal_delta=0.1))


def _case_mpc(scn):
    return _res(cf.rollout(scn, cf.MPC(), _starts(scn, 40), steps=50))


def _case_mpc_mig(scn):
    return _res(cf.rollout(scn, cf.MPC(rule="mig"), _starts(scn, 40), steps=50))


def _case_mpc_record(scn):
    return _res(cf.rollout(scn, cf.MPC(), _starts(scn, 20), steps=30, record=True,
                           histogram=(8, 12)))


def _case_mig(scn):
    from cyberfree.controllers import mode_insertion_gradient

    states = _starts(scn, 90)
    return (mode_insertion_gradient(scn, states),
            mode_insertion_gradient(scn, states, benchmark_policy(scn), terminal=True),
            mode_insertion_gradient(scn, states, _region(scn)))


def _score(scn, sensors, n_tables=5):
    from cyberfree.explore.score import SweepInputs, score_vectors
    from cyberfree.explore.space import design_space
    from cyberfree.metrics import ideal_reference
    from cyberfree.sensors import region_map

    scn = scn.with_changes(montecarlo={"n_eval": 150})
    space = design_space(scn)
    codes = np.asarray(region_map(scn, sensors).codes, dtype=np.int64)
    vectors = [(np.arange(len(codes)) * (t + 1) + t) % scn.n_modes for t in range(n_tables)]
    inputs = SweepInputs(scn, space, benchmark_policy(scn), ideal_reference(scn, "mpc"),
                         scn.montecarlo.n_eval, scn.seeds.eval)
    out = []
    for s in score_vectors(inputs, sensors, codes, vectors):
        out.append(np.array([s.entropy_nats, s.kl_nats, s.mean_cost, s.mean_cost_se,
                             s.mean_final_distance]))
    return tuple(out)


def _case_scoring(scn):
    return _score(scn, parse_sensors("high", scn))


def _seven_sources(scn):
    """The paper's world with a seventh source: 21 comparators, so a design of 17 or more
    finds its regions through the hashed index rather than the direct one."""
    pos = [list(p) for p in scn.source_xy] + [[2.0, 2.0]]
    return scn.with_changes(sources={"positions": pos})


def _case_scoring_hashed(scn):
    s7 = _seven_sources(scn)
    names = ",".join(f"{i}/{j}" for i in range(1, 8) for j in range(i + 1, 8))
    sensors = parse_sensors(names, s7)[:17]
    return _score(s7, sensors, n_tables=2)


def _four_sources(scn):
    """The world with its first four sources: a cell of fewer sources than the generated
    loops read (docs/models.md §2), whose numbers are those of loops made for four."""
    return scn.with_changes(sources={"positions": [list(p) for p in scn.source_xy[:4]]})


def _case_four_sources(scn):
    """A region design, Algorithm 2's inner loop and the table scoring on four sources."""
    s4 = _four_sources(scn)
    names = "1/2,1/3,2/4,1/4"
    sens = parse_sensors(names, s4)
    policy = cf.RegionPolicy(sens, {c: c % s4.n_modes for c in range(1 << len(sens))})
    return (*_res(cf.rollout(s4, policy, _starts(s4))),
            *_goal_modes_inside(s4, benchmark_policy(s4), names),
            *_score(s4, sens, n_tables=2))


CASES = {
    "raster": _case_raster,
    "region": _case_region,
    "fixed": _case_fixed,
    "record": _case_record,
    "raster_record": _case_raster_record,
    "hold": _case_hold,
    "goal_override": _case_goal_override,
    "goal_locations": _case_goal_locations,
    "goal_region": _case_goal_region,
    "region_inside": _case_region_inside,
    "region_inside_other": _case_region_inside_other,
    "mpc": _case_mpc,
    "mpc_mig": _case_mpc_mig,
    "mpc_record": _case_mpc_record,
    "mig": _case_mig,
    "scoring": _case_scoring,
    "scoring_hashed": _case_scoring_hashed,
    "four_sources": _case_four_sources,
}

#: (case, world) -> digest, computed with the hand-tuned kernels of the paper's reproduction
PINS = {
    ('raster', 'quiet'): 'cca783b389a4eb00',
    ('raster', 'diffusion'): 'bf2486510832cd95',
    ('raster', 'receptor'): 'bf2486510832cd95',
    ('raster', 'broken'): 'aae3ab9be326b0a2',
    ('region', 'quiet'): '17b73768ddea8fab',
    ('region', 'diffusion'): '2b1a7bb751afe133',
    ('region', 'receptor'): '44d73da7074ebc6e',
    ('region', 'broken'): '5708234c69e6822d',
    ('fixed', 'quiet'): '3ab71fbfa42adf43',
    ('fixed', 'diffusion'): '65729f714ae5b063',
    ('fixed', 'receptor'): '65729f714ae5b063',
    ('fixed', 'broken'): '3ab71fbfa42adf43',
    ('record', 'quiet'): '79654b3fee7d63a9',
    ('record', 'diffusion'): '4d80658b9ac3b3db',
    ('record', 'receptor'): 'fcf39091789dc5a5',
    ('record', 'broken'): '7336bfcb63a3ce35',
    ('raster_record', 'quiet'): 'b581b56baba89e39',
    ('raster_record', 'diffusion'): '4d0d4193289cd85c',
    ('raster_record', 'receptor'): '4d0d4193289cd85c',
    ('raster_record', 'broken'): 'de9811bcaf175306',
    ('hold', 'quiet'): '1e842f8b12d1dc12',
    ('hold', 'diffusion'): 'd79c08f30fdbc928',
    ('hold', 'receptor'): '110b8caff831102e',
    ('hold', 'broken'): '95ccfc7b01cdcebc',
    ('goal_override', 'quiet'): 'd40cc073434b2c72',
    ('goal_override', 'diffusion'): '90432e62a8d1e8e0',
    ('goal_override', 'receptor'): 'c0ef64a5e6fd79ef',
    ('goal_override', 'broken'): '3fa7e4b668561911',
    ('goal_locations', 'quiet'): '1a8a771bf53d2fe8',
    ('goal_locations', 'diffusion'): '54876b947007887d',
    ('goal_locations', 'receptor'): '045c2343c5086a4d',
    ('goal_locations', 'broken'): '0528ab6395a8794e',
    ('region_inside', 'quiet'): '923d732bb324592b',
    ('region_inside', 'diffusion'): '1e6639d5b781f0a9',
    ('region_inside', 'receptor'): '2214edd65c6dbdc9',
    ('region_inside', 'broken'): 'd3cb182e04be1f9f',
    ('region_inside_other', 'quiet'): 'd0a1a926a9e12392',
    ('region_inside_other', 'diffusion'): 'a7b396c24541528c',
    ('region_inside_other', 'receptor'): '6ccf292ffc014d26',
    ('region_inside_other', 'broken'): 'cf61a95961e665c0',
    ('goal_region', 'quiet'): 'b2c9e8b748f4263a',
    ('goal_region', 'diffusion'): '856aefcb1853b5b6',
    ('goal_region', 'receptor'): '4ddd5aadef54e9eb',
    ('goal_region', 'broken'): 'ff65ef658885edfa',
    ('mpc', 'quiet'): 'e0f2687ab68998e3',
    ('mpc', 'diffusion'): 'd1c391c59d16570c',
    ('mpc', 'receptor'): 'd1c391c59d16570c',
    ('mpc', 'broken'): 'bcbe19d420e20495',
    ('mpc_mig', 'quiet'): '2d40cb3aee3f7c54',
    ('mpc_mig', 'diffusion'): 'c1daf40973ef479a',
    ('mpc_mig', 'receptor'): 'c1daf40973ef479a',
    ('mpc_mig', 'broken'): 'eadfc52ce155185d',
    ('mpc_record', 'quiet'): '579ef9bf857f6d7d',
    ('mpc_record', 'diffusion'): '01ae834343b9b07c',
    ('mpc_record', 'receptor'): '01ae834343b9b07c',
    ('mpc_record', 'broken'): '15901104414fbf33',
    ('mig', 'quiet'): '672178d4e353ece9',
    ('scoring', 'quiet'): 'c88c69e0db63f639',
    ('scoring', 'diffusion'): 'add76952110a9708',
    ('scoring', 'receptor'): 'eaceace4f13347dd',
    ('scoring', 'broken'): '692f82cb56b58f4b',
    ('scoring_hashed', 'quiet'): '32ef4f4142816205',
    ('scoring_hashed', 'diffusion'): 'a58e07eb4a150089',
    ('scoring_hashed', 'receptor'): '4c57fad6ca0c77ef',
    ('scoring_hashed', 'broken'): 'e451d19d260b81ee',
    # computed with loops generated for four sources, before a cell of fewer than six ran
    # the six-source loops
    ('four_sources', 'quiet'): '1bb904f1f30964a7',
    ('four_sources', 'diffusion'): '20ff53845335f05c',
    ('four_sources', 'receptor'): 'f3503598da330ff8',
    ('four_sources', 'broken'): '5655cf5620aeafa3',
}


@pytest.mark.parametrize("case, world", sorted(PINS))
def test_kernel_entry_pinned(scn, case, world):
    assert _digest(*CASES[case](_world(scn, world))) == PINS[case, world]


def _worlds(case):
    # the MIG predicts without noise whatever the scenario's: the quiet world serves all
    return ("quiet",) if case == "mig" else tuple(WORLDS)


def test_every_case_is_pinned_in_every_world():
    assert set(PINS) == {(c, w) for c in CASES for w in _worlds(c)}


if __name__ == "__main__":  # print the pins of the code as it is
    base = cf.paper_scenario()
    for c in CASES:
        for w in _worlds(c):
            print(f"    ({c!r}, {w!r}): {_digest(*CASES[c](_world(base, w)))!r},")
