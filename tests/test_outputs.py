"""Outputs checked before computing and published whole: inputs, --out, names, results folders."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typed_errors import Row, assert_typed_error

import optnav
from optnav.cli import build_parser, configure_output, main, progress_enabled
from optnav.errors import InvalidParameterError as _IPE
from optnav.io import (
    MANIFEST,
    OutputError,
    atomic_write,
    check_input_file,
    check_output_file,
    check_output_folder,
    load_problem,
    read_manifest,
    results_folder,
    safe_name,
    write_json,
)

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"
GOOD = PAPER.read_text()
DEAD_PID = 2**22 + 17  # above Linux's pid_max: never a live process


# -- inputs ----------------------------------------------------------------------------------
def test_fifo_and_devices_are_refused_without_reading(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # opening it for reading would block for ever
    assert_typed_error(lambda: load_problem(fifo), _IPE, "not a regular file")
    assert_typed_error(lambda: load_problem("/dev/zero"), _IPE, "not a regular file")
    for target in ("/dev/zero", str(fifo)):
        toml = tmp_path / "t.toml"
        toml.write_text(GOOD.replace('[reception]   # P(d) = 1 / (offset + d)\nkind = "reciprocal"\n'
                                     "offset = 1.2", f'[reception]\nkind = "table"\nfile = "{target}"'))
        assert_typed_error(lambda t=toml: load_problem(t), _IPE, "reception.file")


def test_input_size_is_bounded(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(GOOD)
    assert check_input_file(big) == big
    assert_typed_error(lambda: check_input_file(big, max_bytes=10), _IPE, "is larger than 10 bytes")


INPUT_ROWS: list[Row] = [
    ("load_problem None", lambda: load_problem(None), _IPE, "problem file"),  # type: ignore[arg-type]
    ("load_problem int", lambda: load_problem(3), _IPE, "problem file"),  # type: ignore[arg-type]
    ("load_problem empty", lambda: load_problem(""), _IPE, "problem file"),
    ("load_problem NUL", lambda: load_problem("a\0b"), _IPE, "problem file"),
    ("load_problem folder", lambda: load_problem(ROOT), _IPE, "is a folder"),
    ("check_input_file bool", lambda: check_input_file(True), _IPE, "problem file"),
    ("safe_name parent", lambda: safe_name("../x"), _IPE, "--name"),
    ("safe_name slash", lambda: safe_name("a/b"), _IPE, "--name"),
    ("safe_name hidden", lambda: safe_name(".x"), _IPE, "--name"),
    ("safe_name dots", lambda: safe_name("a..b"), _IPE, "--name"),
    ("safe_name empty", lambda: safe_name(""), _IPE, "--name"),
    ("safe_name long", lambda: safe_name("x" * 101), _IPE, "--name"),
    ("safe_name int", lambda: safe_name(3), _IPE, "--name"),
    ("output folder is a file", lambda: check_output_folder(PAPER), OutputError, "is an existing file"),
    ("output under a file", lambda: check_output_folder(PAPER / "x"), OutputError, "is a file"),
    ("output file is a folder", lambda: check_output_file(ROOT), OutputError, "is an existing folder"),
    ("output file device", lambda: check_output_file("/dev/null"), OutputError, "not a regular file"),
    ("output file suffix", lambda: check_output_file(ROOT / "x.txt", suffixes=(".csv",)), _IPE, ".csv"),
    ("output path None", lambda: check_output_folder(None), _IPE, "--out"),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in INPUT_ROWS])
def test_bad_paths_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


def test_unwritable_folder_is_refused_before_computing():
    """/proc refuses new files even to root: the probe file is the test, not the permission bits."""
    ro = Path("/proc/optnav-results")
    assert_typed_error(lambda: check_output_folder(ro), OutputError, "cannot be written")
    assert_typed_error(lambda: check_output_file(ro / "g.csv"), OutputError, "cannot be written")


# -- temporary files of killed writers ------------------------------------------------------
def test_atomic_write_cleans_leftovers_of_killed_writers_only(tmp_path):
    dead = tmp_path / f".t.csv.{DEAD_PID}.abcdefgh.tmp"
    old_empty = tmp_path / ".t.csv.abcdefgh.tmp"
    live = tmp_path / f".t.csv.{os.getpid()}.zzzzzzzz.tmp"
    other = tmp_path / f".t.csvx.{DEAD_PID}.abcdefgh.tmp"
    for p in (dead, old_empty, live, other):
        p.write_bytes(b"")
    with atomic_write(tmp_path / "t.csv") as fh:
        fh.write("a\n")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["t.csv", live.name, other.name])


# -- results folders ---------------------------------------------------------------------------
def _fill(folder: Path, *names: str) -> None:
    for name in names:
        write_json(folder / name, {"name": name})


def test_results_folder_is_published_whole_with_a_manifest(tmp_path):
    out = tmp_path / "run"
    with results_folder(out, inputs={"command": "test", "seed": 3}) as staged:
        assert not out.exists()  # built aside
        _fill(staged.path, "a.json", "sub/b.json", "stale.png")
        assert staged.published(staged.path / "sub" / "b.json") == out / "sub" / "b.json"
    manifest = read_manifest(out / MANIFEST)
    assert manifest is not None and manifest["state"] == "complete"
    assert manifest["optnav_version"] == optnav.__version__ and manifest["seed"] == 3
    assert set(manifest["files"]) == {"a.json", "sub/b.json", "stale.png"}
    assert len(manifest["config_hash"]) == 64
    with results_folder(out, inputs={"command": "test", "seed": 7}) as staged:  # a rerun
        _fill(staged.path, "a.json")
    assert sorted(p.name for p in out.rglob("*")) == ["a.json", MANIFEST]  # no stale file of seed 3
    assert read_manifest(out / MANIFEST)["seed"] == 7  # type: ignore[index]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging or old folder left


def test_results_folder_failure_keeps_the_previous_results(tmp_path):
    out = tmp_path / "run"
    with results_folder(out, inputs={"seed": 1}) as staged:
        _fill(staged.path, "a.json")
    before = (out / MANIFEST).read_text()
    with pytest.raises(RuntimeError, match="boom"), results_folder(out, inputs={"seed": 2}) as staged:
        _fill(staged.path, "b.json")
        raise RuntimeError("boom")
    assert (out / MANIFEST).read_text() == before and not (out / "b.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_results_folder_refuses_a_foreign_folder_and_cleans_dead_staging(tmp_path):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    assert_typed_error(lambda: results_folder(foreign, inputs={}).__enter__(), OutputError,
                       "without an optnav")
    assert (foreign / "thesis.tex").read_text() == "precious"
    leftover = tmp_path / f".run.staging-{DEAD_PID}-abcdefgh"
    leftover.mkdir()
    (leftover / "half.csv").write_bytes(b"")
    with results_folder(tmp_path / "run", inputs={}) as staged:
        _fill(staged.path, "a.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "run"]


def test_named_results_share_a_folder(tmp_path):
    with results_folder(tmp_path, name="a", inputs={"n": 1}) as staged:
        _fill(staged.path, "a_x.json", "a_fig.png")
    with results_folder(tmp_path, name="b", inputs={"n": 2}) as staged:
        _fill(staged.path, "b_x.json")
    with results_folder(tmp_path, name="a", inputs={"n": 3}) as staged:  # no figure this time
        _fill(staged.path, "a_x.json")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["a_manifest.json", "a_x.json", "b_manifest.json", "b_x.json"]
    assert list(read_manifest(tmp_path / "a_manifest.json")["files"]) == ["a_x.json"]  # type: ignore[index]


# -- the CLI -----------------------------------------------------------------------------------
def _cli(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_converge_name_stays_inside_out(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = _cli(capsys, "converge", str(PAPER), "--n-e", "1", "--N-e", "1", "--out", str(out),
                        "--name", "../x")
    assert code == 2 and "--name" in err and "internal error" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_converge_json_and_manifest(tmp_path, capsys):
    code, out, err = _cli(capsys, "converge", str(PAPER), "--n-e", "1,2", "--N-e", "1", "--method", "brute",
                          "--out", str(tmp_path), "--name", "p", "--no-plots", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["optnav_version"] == optnav.__version__ and data["command"] == "converge"
    assert data["inputs"]["method"] == "brute" and len(data["cells"]) == 2
    assert {Path(f).name for f in data["files"]} == {"p_convergence.csv", "p_rates.csv", "p_convergence.md",
                                                      "p_continuous.json"}
    manifest = read_manifest(tmp_path / "p_manifest.json")
    assert manifest is not None and set(manifest["files"]) == {Path(f).name for f in data["files"]}


def test_sweep_json_summary(tmp_path, capsys):
    code, out, err = _cli(capsys, "sweep", "grid", "--n-e", "1", "--N-e", "1,2", "--scheduler", "serial",
                          "--out", str(tmp_path / "g.csv"), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["rows"] == 2 and data["path"] == str(tmp_path / "g.csv")
    assert data["optnav_version"] == optnav.__version__ and data["inputs"]["kind"] == "grid"


def test_every_command_has_quiet_and_verbose():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, sub_parser in sub.choices.items():  # type: ignore[union-attr]
        flags = {s for a in sub_parser._actions for s in a.option_strings}
        assert {"--quiet", "-q", "--verbose", "-v"} <= flags, name
        assert "--planner" not in sub_parser.format_help(), name  # one name: --method


def test_planner_is_a_deprecated_alias_of_method(capsys):
    for command in ("simulate", "reproduce"):
        args = build_parser().parse_args([command, "--out", "x", "--planner", "brute"])
        assert args.method == "brute"
        configure_output(args)
        assert "--planner is deprecated, use --method" in capsys.readouterr().err
        args = build_parser().parse_args([command, "--out", "x", "--planner", "brute", "--quiet"])
        configure_output(args)
        assert capsys.readouterr().err == ""


def test_progress_is_off_when_stderr_is_not_a_terminal(capsys):
    args = build_parser().parse_args(["sweep", "grid"])
    assert not progress_enabled(args)  # pytest's captured stderr is not a terminal
