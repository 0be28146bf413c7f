"""Every bad input is refused the same way: the project's one-line error (exit code 2 at the
command line, nothing written, no traceback). Generated broken scenario files and option
values (hypothesis, derandomized so that every run tries the same cases) and a table of
broken invocations of every command."""

import json
import math
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cyberfree as cf
from cyberfree.cli import main
from cyberfree.cli._common import InputError
from cyberfree.cli.actuation_first import parse_positive, parse_resolution
from cyberfree.memory import MemoryLimitError, parse_bytes
from cyberfree.synthesis.sensing_first import ActuatorError, parse_actuators

PROJECT_ERRORS = (cf.ScenarioError, cf.SensorError, MemoryLimitError, InputError,
                  ActuatorError)


# ----------------------------------------------------------------------------------------
# TOML text of any generated table (the scenario layer reads TOML, so broken files are TOML)
# ----------------------------------------------------------------------------------------
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(data: dict) -> str:
    """``data`` as TOML: top-level scalars first, then one table per top-level dict."""
    lines = [f"{json.dumps(k)} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for key, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{json.dumps(key)}]")
            lines += [f"{json.dumps(k)} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def test_toml_text_round_trips(scn):
    import tomllib

    assert tomllib.loads(toml_text(scn.model_dump())) == scn.model_dump()


# ----------------------------------------------------------------------------------------
# Property: the validation layer raises nothing but its one-line errors
# ----------------------------------------------------------------------------------------
PAPER = cf.paper_scenario().model_dump()
PATHS = [(s, k) for s, t in PAPER.items() if isinstance(t, dict) for k in t]
PATHS += [("name", None), ("base", None), ("colour", None), ("sources", None)]

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10, max_value=10),
    st.text(max_size=8),
)
values = st.one_of(
    scalars,
    st.lists(st.one_of(st.floats(min_value=-20, max_value=20), st.integers(-3, 50)),
             max_size=6),
    st.lists(st.lists(st.one_of(st.floats(min_value=-10, max_value=10), st.floats()),
                      min_size=1, max_size=5), max_size=10),
    st.lists(st.lists(st.integers(0, 4), min_size=2, max_size=2), min_size=1, max_size=12),
    st.dictionaries(st.sampled_from(["x", "n_eval", "a"]), scalars, max_size=2),
)
mutations = st.lists(st.tuples(st.sampled_from(PATHS), st.one_of(st.none(), values)),
                     min_size=1, max_size=3)


def _mutated(changes) -> dict:
    data = json.loads(json.dumps(PAPER))
    for (section, key), value in changes:
        target, name = (data, section) if key is None else (data.get(section), key)
        if not isinstance(target, dict):
            continue
        if value is None:  # TOML has no null: None means "leave the key out"
            target.pop(name, None)
        else:
            target[name] = value
    return data


def _assert_one_line(err: Exception) -> None:
    msg = str(err)
    assert msg and "\n" not in msg, msg


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutations)
def test_broken_scenarios_give_only_one_line_errors(changes):
    data = _mutated(changes)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cell.toml"
        path.write_text(toml_text(data))
        try:
            scn = cf.check_scenario(path)
        except (cf.ScenarioError, MemoryLimitError) as err:
            _assert_one_line(err)
            return
    # accepted: everything derived from it works
    facts = cf.scenario_facts(scn)
    assert facts.design_space == (2 ** len(facts.distinct) - 1) * (2 ** len(facts.actuators) - 1)
    assert facts.model == "point" and len(facts.actuators) == len(facts.sources)
    assert facts.steps >= 1 and facts.evaluation_bytes > 0


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.text(max_size=200))
def test_any_text_is_a_scenario_or_one_line_error(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cell.toml"
        path.write_bytes(text.encode("utf-8", errors="surrogatepass"))  # may be invalid UTF-8
        try:
            cf.load_scenario(path)
        except cf.ScenarioError as err:
            _assert_one_line(err)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.one_of(st.text(max_size=12), st.sampled_from(["paper", "paper.toml", "../x"])))
def test_any_base_is_resolved_or_one_line_error(base):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cell.toml"
        path.write_text(f"base = {json.dumps(base)}\n")
        try:
            cf.load_scenario(path)
        except cf.ScenarioError as err:
            _assert_one_line(err)


option_text = st.one_of(st.text(max_size=20),
                        st.from_regex(r"-?[0-9.e+]{0,8}\s*[a-zA-Z]{0,4}", fullmatch=True),
                        st.from_regex(r"[0-9 ,;/x-]{0,12}", fullmatch=True))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(option_text)
def test_option_parsers_raise_only_one_line_errors(text):
    scn = cf.paper_scenario()
    for parse in (lambda t: parse_resolution(t), lambda t: parse_positive(t, "--eps-h"),
                  lambda t: parse_bytes(t, "--max-memory"), lambda t: cf.parse_sensors(t, scn),
                  lambda t: parse_actuators(t, scn)):
        try:
            parse(text)
        except PROJECT_ERRORS as err:
            _assert_one_line(err)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.text(alphabet="0123456789.,-+eainf ", max_size=16))
def test_simulate_start_is_run_or_refused(text):
    res = CliRunner().invoke(main, ["simulate", "--start", text, "--mode", "1", "--steps", "2",
                                    "--json"])
    assert res.exit_code in (0, 2), res.output
    if res.exit_code == 2:
        assert res.stderr.startswith("error:") and res.stderr.count("\n") == 1


# ----------------------------------------------------------------------------------------
# Table: broken invocations of every command
# ----------------------------------------------------------------------------------------
BROKEN = [
    # global
    (["nonsense"], "No such command 'nonsense'"),
    (["--max-memory", "lots", "sensors"], "--max-memory must be a size"),
    (["--max-memory", "1KiB", "simulate", "--start", "1,1", "--mode", "1"], "memory cap"),
    # simulate
    (["simulate", "--mode", "1"], "Missing option '--start'"),
    (["simulate", "--start", "1,a", "--mode", "1"], "--start"),
    (["simulate", "--start", "1,nan", "--mode", "1"], "finite"),
    (["simulate", "--start", "9,9", "--mode", "1"], "inside the workspace"),
    (["simulate", "--start", "1,1", "--mode", "x"], "'--mode'"),
    (["simulate", "--start", "1,1", "--mode", "7"], "--mode must be in 0..6"),
    (["simulate", "--start", "1,1", "--controller", "fast"], "'--controller'"),
    (["simulate", "--start", "1,1", "--mode", "1", "--steps", "1000000000"], "memory cap"),
    (["simulate", "--start", "1,1", "--mode", "1", "--scenario", "{bad}"], "cost.Q"),
    # evaluate
    (["evaluate"], "Missing option '--controller'"),
    (["evaluate", "--controller", "zero", "--n", "1e3", "--out", "{out}"], "'--n'"),
    (["evaluate", "--controller", "zero", "--n", "-5", "--out", "{out}"], "--n"),
    (["evaluate", "--controller", "zero", "--seed", "-1", "--out", "{out}"], "--seed"),
    (["evaluate", "--controller", "zero", "--n", "1000000000000", "--out", "{out}"],
     "memory cap"),
    (["evaluate", "--controller", "zero", "--out", "{file}"], "is a file"),
    (["evaluate", "--controller", "zero", "--out", "{file}/sub"], "is a file"),
    (["evaluate", "--controller", "zero", "--scenario", "{bad}", "--out", "{out}"], "cost.Q"),
    (["evaluate", "--controller", "zero", "--scenario", "{missing}"], "neither a built-in"),
    (["evaluate", "--controller", "zero", "--diffusion", "-1", "--out", "{out}"],
     "--diffusion must be a finite number"),
    (["evaluate", "--controller", "zero", "--diffusion", "nan", "--out", "{out}"],
     "--diffusion must be a finite number"),
    (["evaluate", "--controller", "zero", "--sensor-noise", "inf", "--out", "{out}"],
     "--sensor-noise must be a finite number"),
    (["evaluate", "--controller", "zero", "--fail", "7", "--out", "{out}"],
     "actuator 7 does not exist"),
    (["evaluate", "--controller", "zero", "--fail", "1,x", "--out", "{out}"], "--fail"),
    (["evaluate", "--controller", "zero", "--noise-seed", "-3", "--out", "{out}"],
     "--noise-seed"),
    # score
    (["score"], "Missing argument 'DESIGN'"),
    (["score", "{missing}", "--out", "{out}"], "no such file"),
    (["score", "{file}", "--out", "{out}"], "not a design file"),
    (["score", "{file}", "--diffusion", "-0.5", "--out", "{out}"], "--diffusion"),
    (["score", "{file}", "--fail", "0", "--out", "{out}"], "actuator 0 does not exist"),
    (["score", "{file}", "--sweep", "wind=1,2", "--out", "{out}"], "--sweep must be KIND="),
    (["score", "{file}", "--sweep", "diffusion=0,-1", "--out", "{out}"], "--sweep diffusion"),
    (["score", "{file}", "--sweep", "sensor=a", "--out", "{out}"], "levels must be numbers"),
    # bench
    (["bench", "--n", "0"], "positive"),
    (["bench", "--repeats", "x"], "'--repeats'"),
    (["bench", "--n", "1000000000000"], "memory cap"),
    # reproduce
    (["reproduce"], "Missing option '--out'"),
    (["reproduce", "--out", "{used}"], "not a previous reproduction"),
    (["reproduce", "--out", "{file}/sub"], "is a file"),
    (["reproduce", "--out", "{out}", "--seed", "x"], "'--seed'"),
    (["reproduce", "--out", "{out}", "--seed", "-1"], "--seed -1: every scenario seed"),
    (["reproduce", "--out", "{out}", "--scenario", "{bad}"], "cost.Q"),
    # design actuation-first
    (["design", "actuation-first", "--eps-h", "nan", "--out", "{out}"], "--eps-h"),
    (["design", "actuation-first", "--eps-j", "-1", "--out", "{out}"], "--eps-j"),
    (["design", "actuation-first", "--resolution", "40x", "--out", "{out}"], "--resolution"),
    (["design", "actuation-first", "--chattering-resolution", "2000x2000"], "more than"),
    (["design", "actuation-first", "--out", "{file}"], "not a directory"),
    (["design", "actuation-first", "--scenario", "{bad}", "--out", "{out}"], "cost.Q"),
    # design project-sensors
    (["design", "project-sensors"], "Missing option '--sensors'"),
    (["design", "project-sensors", "--sensors", "1/9", "--out", "{out}"], "unknown source"),
    (["design", "project-sensors", "--sensors", "1/2,2/1", "--out", "{out}"], "twice"),
    (["design", "project-sensors", "--sensors", "", "--out", "{out}"], "empty"),
    (["design", "project-sensors", "--sensors", "low", "--reference", "{missing}",
      "--out", "{out}"], "no such file"),
    (["design", "project-sensors", "--sensors", "low", "--reference", "{file}",
      "--out", "{out}"], "not a policy file"),
    (["design", "project-sensors", "--sensors", "low", "--out", "{file}"], "is a file"),
    (["design", "project-sensors", "--sensors", "low", "--scenario", "{bad}"], "cost.Q"),
    # design learn
    (["design", "learn"], "Missing option '--sensors'"),
    (["design", "learn", "--sensors", "1/9", "--out", "{out}"], "unknown source"),
    (["design", "learn", "--sensors", "low", "--memory-bits", "2", "--out", "{out}"],
     "not yet available"),
    (["design", "learn", "--sensors", "low", "--actuators", "8", "--out", "{out}"],
     "--actuators"),
    (["design", "learn", "--sensors", "low", "--episodes", "0", "--out", "{out}"],
     "--episodes"),
    (["design", "learn", "--sensors", "low", "--out", "{file}"], "is a file"),
    # design sensing-first
    (["design", "sensing-first", "--actuators", "1,9", "--out", "{out}"], "--actuators"),
    (["design", "sensing-first", "--actuators", "", "--out", "{out}"], "--actuators"),
    (["design", "sensing-first", "--out", "{file}"], "not a directory"),
    (["design", "sensing-first", "--scenario", "{bad}", "--out", "{out}"], "cost.Q"),
    (["design", "nothing"], "No such command 'nothing'"),
    # sensors
    (["sensors", "--scenario", "{bad}"], "cost.Q"),
    (["sensors", "--bogus"], "No such option '--bogus'"),
    # scenario
    (["scenario", "show"], "Missing argument 'FILE'"),
    (["scenario", "show", "{missing}"], "neither a built-in"),
    (["scenario", "show", "{bad}", "--json"], "cost.Q"),
    (["scenario", "check", "{bad}"], "cost.Q"),
    (["scenario", "check", "{nan}"], "dynamics.dt"),
    (["scenario", "frobnicate"], "No such command 'frobnicate'"),
    # explore, export
    (["explore", "--sensors", "9/9", "--out", "{out}"], "--sensors"),
    (["explore", "--out", "{file}"], "not a directory"),
    (["explore", "--scenario", "{bad}", "--out", "{out}"], "cost.Q"),
    (["export", "--design", "1/2:1", "--out", "{out}"], "Missing argument 'STORE_DIR'"),
    (["export", "{used}", "--design", "1/2:1", "--out", "{out}"], "not an explore store"),
    (["explore", "--tables", "best", "--out", "{out}"], "--tables"),
    (["explore", "--table-objective", "kl", "--out", "{out}"], "--tables optimised"),
    (["explore", "--tables", "optimised", "--table-objective", "cost+kl", "--weight", "-2",
      "--out", "{out}"], "--weight"),
    # design optimise, compare
    (["design", "optimise", "--sensors", "low", "--table-objective", "speed", "--out",
      "{out}"], "--table-objective"),
    (["design", "optimise", "--sensors", "low", "--weight", "1", "--out", "{out}"],
     "--weight is only for"),
    (["design", "optimise", "--sensors", "9/9", "--out", "{out}"], "9/9"),
    (["design", "optimise", "--sensors", "medium", "--exact", "--out", "{out}"], "--exact"),
    (["compare", "{used}"], "Missing argument"),
    (["compare", "{used}", "{used}", "--figure", "{out}/c.png"], "not an explore store"),
]


@pytest.fixture
def places(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "paper"\n[cost]\nQ = [1.0, 1.0, -1.0, 1.0]\n')
    nan = tmp_path / "nan.toml"
    nan.write_text('base = "paper"\n[dynamics]\ndt = nan\n')
    file = tmp_path / "notes.txt"
    file.write_text("a user's file\n")
    used = tmp_path / "mine"
    used.mkdir()
    (used / "keep.txt").write_text("keep\n")
    return {"bad": bad, "nan": nan, "file": file, "used": used, "out": tmp_path / "out",
            "missing": tmp_path / "missing.toml"}


@pytest.mark.parametrize("args, fragment", BROKEN, ids=[" ".join(a)[:60] for a, _ in BROKEN])
def test_broken_invocation_is_one_line_exit_2_nothing_written(places, args, fragment,
                                                              monkeypatch):
    monkeypatch.setenv("CYBERFREE_MAX_MEMORY", "4GiB")  # restored after --max-memory rows
    argv = [a.format(**places) for a in args]
    res = CliRunner().invoke(main, argv)
    assert res.exit_code == 2, (res.output, res.exception)
    assert "Traceback" not in res.output
    assert res.stderr.startswith("error: ") and res.stderr.count("\n") == 1, res.stderr
    assert fragment in res.stderr, res.stderr
    assert not places["out"].exists()
    assert places["file"].read_text() == "a user's file\n"
    assert sorted(p.name for p in places["used"].iterdir()) == ["keep.txt"]


def test_the_table_covers_every_command():
    def leaves(group, path=()):
        for name, cmd in group.commands.items():
            if hasattr(cmd, "commands"):
                yield from leaves(cmd, (*path, name))
            else:
                yield (*path, name)

    groups = {name for name, cmd in main.commands.items() if hasattr(cmd, "commands")}
    covered = {tuple(args[:2]) if args[0] in groups else (args[0],) for args, _ in BROKEN}
    missing = set(leaves(main)) - covered
    assert not missing, f"add broken invocations for {sorted(missing)}"
