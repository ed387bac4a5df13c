"""The validation layer (monitorgp.cli.inputs) and a property test of the whole command line.

Every numeric option and file argument of every command goes through one of the layer's parsers
(checked by introspecting the commands, so a new option cannot bypass it). Then hypothesis draws
command lines for every command — numbers of any size and sign, nan and inf, empty and binary
files, FIFOs, devices, directories, paths that cannot exist — and each must end with status 0 or 2,
a refusal in exactly one line, no traceback, and the store it was given unchanged.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import shutil
import signal
import typing
from contextlib import redirect_stderr, redirect_stdout
from io import StringIO
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from monitorgp.cli import app, inputs, run

COMMANDS = {info.name or info.callback.__name__.replace("_", "-"): info.callback for info in app.registered_commands}
#: Commands cheap enough to run for real with small valid values; the others are always given
#: one value the layer must refuse, so that a drawn command line never starts a study.
LIGHT = {"show", "random", "strategies", "simulate", "analyze", "status", "export", "judge", "presets"}
#: Annotations that mean a number or a path: each such parameter must have a parser of the layer.
CHECKED_KINDS = (int, float, Path, inputs.Distances)


def _base(annotation):
    """The type inside Optional[...] and list[...]."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) in (list, typing.Union) or (args and typing.get_origin(annotation) is not None):
        return _base(args[0]) if args else annotation
    return annotation


def parameters(callback):
    """(name, typer's Option/ArgumentInfo, annotation) of each parameter of a command."""
    hints = typing.get_type_hints(callback)
    return [(name, p.default, hints[name]) for name, p in inspect.signature(callback).parameters.items()]


def unchecked_parameters(callback) -> list[str]:
    """Numeric or path parameters, and positional arguments, that bypass the validation layer."""
    out = []
    for name, info, annotation in parameters(callback):
        positional = type(info).__name__ == "ArgumentInfo"
        if (positional or _base(annotation) in CHECKED_KINDS) and not isinstance(info.parser, inputs._Checked):
            out.append(name)
    return out


def test_every_numeric_option_and_file_argument_goes_through_the_validation_layer():
    assert len(COMMANDS) >= 16
    assert {name: bad for name, fn in COMMANDS.items() if (bad := unchecked_parameters(fn))} == {}


def test_the_coverage_check_sees_an_option_that_bypasses_the_layer():
    import typer

    def command(seed: int = typer.Option(0, "--seed"), out: Path = typer.Option(Path("x"), "--out"),
                noise: float = typer.Option(0.2, "--noise", parser=inputs.NOISE), name: str = typer.Option("")):
        pass

    assert unchecked_parameters(command) == ["seed", "out"]


# ----------------------------------------------------------------------------- the parsers


@pytest.mark.parametrize(("parser", "text"), [
    (inputs.SEED, "-5"), (inputs.SEED, str(2**63)), (inputs.SEED, "1e3"), (inputs.SEED, "9" * 5000),
    (inputs.count(10), "0"), (inputs.count(10), "11"), (inputs.count(10), "nan"), (inputs.count(10), " "),
    (inputs.NOISE, "nan"), (inputs.NOISE, "-0.1"), (inputs.NOISE, "inf"), (inputs.NOISE, "1e400"),
    (inputs.DISTANCE, "0"), (inputs.DISTANCE, "10-2"), (inputs.DISTANCE, "1e400"), (inputs.DISTANCE, "2 - "),
    (inputs.SCHEDULER, "tcp://host:0"), (inputs.SCHEDULER, "udp://h:1"), (inputs.INTERFACE, "a b"),
    (inputs.PNG, "x.jpg"), (inputs.ASSIGNMENT, "=3"), (inputs.ASSIGNMENT, "population"),
])
def test_a_parser_refuses_in_one_line_what_it_cannot_mean(parser, text):
    import typer

    with pytest.raises(typer.BadParameter) as caught:
        parser(text)
    message = caught.value.message
    assert "\n" not in message and len(message) < 200 and ("expected" in message or "must" in message)


def test_the_parsers_accept_what_they_mean():
    assert inputs.SEED("0") == 0 and inputs.SEED(str(2**63 - 1)) == 2**63 - 1 and inputs.SEED(7) == 7
    assert inputs.count(10)("10") == 10
    assert inputs.NOISE("0") == 0.0 and inputs.NOISE("1e-3") == 0.001
    assert inputs.DISTANCE("5") == (5.0, 5.0) and inputs.DISTANCE(" 2 - 10 ") == (2.0, 10.0)
    assert inputs.SCHEDULER("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786" and inputs.SCHEDULER("local") == "local"


def test_file_kinds_are_refused_without_reading_them(tmp_path):
    import typer

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for parser in (inputs.PROGRAM, inputs.CONFIG, inputs.EXPERIMENT, inputs.STORE):
        for path, kind in ((fifo, "a FIFO"), ("/dev/zero", "a device"), (tmp_path, "a directory")):
            with pytest.raises(typer.BadParameter, match=kind):
                parser(str(path))
    big = tmp_path / "big.mgp"
    with open(big, "wb") as handle:
        handle.truncate(2 << 20)  # sparse: 2 MiB that take no disk
    with pytest.raises(typer.BadParameter, match="at most 1 MiB"):
        inputs.PROGRAM(str(big))


def test_read_text_stops_at_its_limit_whatever_the_file_claims(tmp_path):
    from monitorgp.files import FileInputError, read_text

    with pytest.raises(FileInputError, match="a device"):
        read_text("/dev/zero")  # would never end if read whole
    grown = tmp_path / "grown.mgp"
    grown.write_bytes(b"MOVE\n" * 1000)
    with pytest.raises(FileInputError, match="at most 100 bytes"):
        read_text(grown, "program file", limit=100)
    assert read_text(grown, limit=5000) == "MOVE\n" * 1000


# ----------------------------------------------------------------------------- the property test

NUMBERS = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e308", "1e400", "-0", "0", "1e-400", "", " ", "0x10", "1_000",
                     "9" * 40, "abc", "2-10", "-3", "\x00", "１"]),
)
TEXT = st.text(max_size=12)


def _paths(tmp: Path) -> dict[str, Path | str]:
    """One path of every kind, made afresh in ``tmp`` for each example."""
    fifo = tmp / "fifo"
    os.mkfifo(fifo)
    (tmp / "empty.mgp").write_bytes(b"")
    (tmp / "binary.mgp").write_bytes(b"\xff\xfe\x00\x01garbage")
    (tmp / "nul.mgp").write_bytes(b"MAIN:\n  MOVE\x00\n")
    (tmp / "good.mgp").write_text("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  MOVE\n")
    (tmp / "bad.toml").write_text("[experiment\nnoise = ")
    (tmp / "ga.toml").write_text("[ga]\npopulation = 1e999\n")
    with open(tmp / "sparse.toml", "wb") as handle:
        handle.truncate(3 << 20)
    (tmp / "dir").mkdir()
    (tmp / "loop").symlink_to(tmp / "loop")
    return {
        "missing": tmp / "missing", "fifo": fifo, "zero": "/dev/zero", "null": "/dev/null", "dir": tmp / "dir",
        "empty": tmp / "empty.mgp", "binary": tmp / "binary.mgp", "nul": tmp / "nul.mgp", "good": tmp / "good.mgp",
        "bad_toml": tmp / "bad.toml", "ga_toml": tmp / "ga.toml", "sparse": tmp / "sparse.toml",
        "under_file": tmp / "good.mgp" / "sub", "loop": tmp / "loop", "nul_name": "a\x00b",
        "store": tmp / "store.db", "new": tmp / "new.db", "out": tmp / "out", "png": tmp / "plot.png",
        "here": tmp,
    }


def _valid(parser, paths) -> st.SearchStrategy[str]:
    """Cheap values the parser accepts (a drawn command line stays quick to run)."""
    if isinstance(parser, inputs.Integer):
        return st.integers(parser.least, min(parser.most, parser.least + 3)).map(str)
    if isinstance(parser, inputs.Number):
        return st.sampled_from(["0", "0.2", "1", "5", "50"])
    if isinstance(parser, inputs.DistanceRange):
        return st.sampled_from(["2-10", "5", "1-4", "49-50"])
    if parser is inputs.PROGRAM:
        return st.sampled_from(["pr", "nothing", str(paths["good"])])
    if isinstance(parser, inputs.StorePath):
        return st.sampled_from([str(paths["store"]), str(paths["new"])])
    if isinstance(parser, inputs.OutputDirectory):
        return st.sampled_from([str(paths["out"]), str(paths["here"])])
    if isinstance(parser, inputs.OutputFile):
        return st.just(str(paths["png"]))
    if isinstance(parser, inputs.OneOf):
        return st.sampled_from(parser.choices)
    if isinstance(parser, inputs.Assignment):
        return st.sampled_from(["population=10", "sim.monitor_cost=5", "population=nan", "nosuchfield=1",
                                "population=1e999", "sim.step_budget=99999999", "ga.mutation_rate=-1"])
    if isinstance(parser, inputs.SchedulerAddress):
        return st.sampled_from(["local", "tcp://127.0.0.1:1"])
    if isinstance(parser, inputs.Interface):
        return st.just("127.0.0.1")
    if parser is inputs.EXPERIMENT:
        return st.sampled_from(["quick", str(paths["bad_toml"])])
    return st.sampled_from([str(paths["good"]), str(paths["ga_toml"])])  # InputFile


def _refused(parser, paths) -> st.SearchStrategy[str]:
    """Values the parser must refuse (at least one per command line of a costly command)."""
    if isinstance(parser, inputs.Integer):
        return st.sampled_from([str(parser.least - 1), str(parser.most + 1), "nan", "", "1.5", "\x00"])
    if isinstance(parser, inputs.Number):
        return st.sampled_from(["nan", "inf", "-1", "1e400", "x"])
    if isinstance(parser, inputs.DistanceRange):
        return st.sampled_from(["0", "-3", "10-2", "nan", "1e400"])
    if isinstance(parser, (inputs.NameOrFile, inputs.InputFile)):
        return st.sampled_from([str(paths[k]) for k in ("fifo", "zero", "dir", "sparse", "nul_name")])
    if isinstance(parser, inputs.StorePath):
        return st.sampled_from([str(paths[k]) for k in ("fifo", "zero", "null", "dir")])
    if isinstance(parser, inputs.OutputDirectory):
        return st.sampled_from([str(paths["good"]), str(paths["under_file"])])
    if isinstance(parser, inputs.OutputFile):
        return st.sampled_from(["x.jpg", str(paths["dir"]) + "/../dir.png", str(paths["under_file"]) + ".png"])
    if isinstance(parser, inputs.OneOf):
        return st.just("no-such-name")
    if isinstance(parser, inputs.Assignment):
        return st.sampled_from(["=3", "novalue"])
    if isinstance(parser, inputs.SchedulerAddress):
        return st.sampled_from(["udp://x:1", "tcp://h:0", "tcp://a b:1"])
    return st.just("bad host")  # Interface


def _any(paths) -> st.SearchStrategy[str]:
    return st.one_of(NUMBERS, TEXT, st.sampled_from([str(p) for p in paths.values()]))


@st.composite
def command_lines(draw, paths):
    """A command and an argument list for it: each option left out, refused, valid, or anything."""
    name = draw(st.sampled_from(sorted(COMMANDS)))
    checked, args, positional = [], [], []
    for _, info, annotation in parameters(COMMANDS[name]):
        flags = [f for f in (info.param_decls or ()) if f.startswith("-")]
        is_argument = type(info).__name__ == "ArgumentInfo"
        if isinstance(info.parser, inputs._Checked):
            checked.append((flags, info.parser, is_argument))
        required = is_argument or info.default is ...
        if not required and not draw(st.booleans()):
            continue
        if _base(annotation) is bool:
            flag = flags[0].split("/")[draw(st.integers(0, len(flags[0].split("/")) - 1))]
            args.append([flag])
            continue
        if isinstance(info.parser, inputs._Checked):
            # Mostly valid, so that the light commands run for real; else refused, or anything.
            kind = draw(st.integers(0, 9))
            value = draw(_valid(info.parser, paths) if kind < 6 else _refused(info.parser, paths) if kind < 8
                         else _any(paths))
        else:
            value = draw(st.one_of(TEXT, st.sampled_from(["tiny-source", "obstacle_size=1", "="])))
        if is_argument:
            positional.append(value)
        else:
            args.append([draw(st.sampled_from(flags)), value])
    if name not in LIGHT:
        flags, parser, is_argument = draw(st.sampled_from(checked))
        value = draw(_refused(parser, paths))
        if is_argument:
            positional = [value]
        else:  # in place of any value drawn for it: of a repeated option, the last one counts
            args = [pair for pair in args if pair[0] not in flags] + [[flags[0], value]]
    order = draw(st.permutations(args))
    return [name, *positional, *[word for pair in order for word in pair]]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class _Hung(Exception):
    pass


def _alarm(signum, frame):
    raise _Hung


@settings(max_examples=int(os.environ.get("MONITORGP_CLI_EXAMPLES", "120")), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_command_line_ends_in_status_0_or_2_in_one_line_and_changes_no_store(data, atlas_store, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("argv")
    paths = _paths(tmp)
    shutil.copy(atlas_store[0], paths["store"])
    before = _digest(paths["store"])
    argv = data.draw(command_lines(paths))
    listing = sorted(p.name for p in tmp.iterdir())
    out, err = StringIO(), StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(60)  # a command that hangs (a FIFO read, /dev/zero) fails the test instead
    cwd = os.getcwd()
    try:
        os.chdir(tmp)  # default paths (results.db, report/) land in the example's directory
        with redirect_stdout(out), redirect_stderr(err):
            status = run(argv)
    except _Hung:
        pytest.fail(f"hung: {argv!r}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(cwd)
    text = out.getvalue() + err.getvalue()
    assert status in (0, 2), (argv, status, text[-2000:])
    assert "Traceback" not in text, argv
    assert _digest(paths["store"]) == before, argv  # no command changes a store it only reads or refuses
    if status == 2:
        lines = err.getvalue().splitlines()
        assert len(lines) == 1 and lines[0].startswith("monitorgp: error: "), (argv, err.getvalue())
        # Nothing written: no new file in the example's directory (SQLite's -shm/-wal of a store
        # opened read-only aside).
        after = sorted(p.name for p in tmp.iterdir() if not p.name.endswith(("-shm", "-wal")))
        assert after == [n for n in listing if not n.endswith(("-shm", "-wal"))], (argv, after)
    if argv[0] not in LIGHT:
        assert status == 2, argv


# ----------------------------------------------------------------------------- values behind the options


def _field_names():
    from monitorgp.config import field_types
    from monitorgp.evolve import GAParams
    from monitorgp.sim import SimParams

    return sorted(field_types(GAParams)) + [f"sim.{name}" for name in field_types(SimParams)]


VALUES = st.one_of(NUMBERS, TEXT, st.sampled_from(["true", "false", "[1, 2]", '"fixed"', "{}", "nan", "1e999"]))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(sets=st.lists(st.tuples(st.sampled_from(_field_names()) | TEXT, VALUES), min_size=1, max_size=4))
def test_any_set_values_give_parameters_or_one_line(sets):
    """``--set NAME=VALUE`` of any field with any value: parameters, or a one-line UserError."""
    from monitorgp.cli.common import resolve_parameters
    from monitorgp.cli.inputs import UserError

    try:
        ga, sim = resolve_parameters(None, [f"{name}={value}" for name, value in sets])
    except UserError as exc:
        assert "\n" not in str(exc)
        return
    ga.check_fits(sim)  # what the run would check next; any other exception fails the test


@settings(max_examples=200, deadline=None, derandomize=True)
@given(text=st.lists(st.tuples(st.sampled_from(["obstacle_size", "goal_spread", "monitor_cost", "language",
                                                "sensor_range", "nope"]) | TEXT, VALUES), max_size=3)
       .map(lambda items: ",".join(f"{k}={v}" for k, v in items)) | TEXT)
def test_any_candidate_gives_a_model_or_one_line(text):
    from monitorgp.config import ConfigError
    from monitorgp.studies.model_selection import Candidate

    try:
        Candidate.parse(text)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(noise=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 10**20)), max_size=3),
       distance=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 10**20)),
                         min_size=2, max_size=2),
       seed=st.integers(-5, 2**70), seeds=st.integers(-2, 10**9))
def test_any_experiment_file_gives_an_experiment_or_one_line_naming_the_field(noise, distance, seed, seeds):
    import math

    from monitorgp.config import ConfigError
    from monitorgp.experiment import parse_experiment

    def toml(x):
        return "nan" if isinstance(x, float) and math.isnan(x) else ("inf" if x == math.inf else "-inf" if x == -math.inf
                                                                       else repr(x))

    text = (f"[experiment]\nname = \"x\"\nnoise = [{', '.join(map(toml, noise))}]\n"
            f"distances = [[{toml(distance[0])}, {toml(distance[1])}]]\nseed = {seed}\nseeds = {seeds}\n")
    try:
        experiment = parse_experiment(text, "x.toml", "x")
    except ConfigError as exc:
        assert "\n" not in str(exc) and "x.toml" in str(exc)
        return
    from monitorgp.sim import check_condition

    for cell in experiment.cells():  # everything accepted is a condition the model can mean
        check_condition(cell.condition.noise, cell.condition.distance, experiment.sim)
