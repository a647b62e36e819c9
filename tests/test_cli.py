"""``optnav plan``: one JSON object on stdout; flags override the file; clean one-line errors."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import optnav
from optnav.cli import main
from optnav.errors import InvalidParameterError as _IPE  # noqa: F401

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"
GOOD = "d0 = 50.0\nT = 50.0\nN = 50\nD1 = 10.0\nD2 = 110.0\nh = 0.3\neps = 0.95\n"


def _toml(tmp: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp / name
    path.write_bytes(text.encode())
    return path


ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "examples" / "paper.toml")
KEYS = {"value", "risk", "rates", "distance", "status", "method", "seconds"}


def _run(capsys, *argv):
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_exact_json(capsys):
    code, out, err = _run(capsys, PAPER, "--n-e", "5", "--N-e", "5", "--method", "exact", "--json")
    assert code == 0, err
    assert out.count("\n") == 1  # exactly one JSON object, one line
    data = json.loads(out)
    assert KEYS <= set(data)
    assert data["method"] == "exact" and data["status"] == "optimal"
    assert abs(data["value"] - 0.9484233723) < 1e-10
    np.testing.assert_allclose(data["rates"], [0.3, 0.3, -0.24, -0.24, -0.18])
    assert len(data["distance"]) == 51
    assert data["seconds"] >= 0
    ev = optnav.evaluate_rates(optnav.paper_problem(), data["rates"])
    assert math.isclose(ev.value, data["value"], rel_tol=1e-12)
    assert math.isclose(ev.risk, data["risk"], rel_tol=1e-12)


def test_plan_brute_agrees(capsys):
    _, exact, _ = _run(capsys, PAPER, "--n-e", "3", "--N-e", "4")
    code, brute, err = _run(capsys, PAPER, "--n-e", "3", "--N-e", "4", "--method", "brute")
    assert code == 0, err
    assert json.loads(brute)["method"] == "brute"
    assert math.isclose(json.loads(brute)["value"], json.loads(exact)["value"], rel_tol=1e-12)


@pytest.mark.parametrize("flags, field, expected", [
    (["--eps", "1.2"], "eps", 1.2),
    (["--d0", "60"], "d0", 60.0),
    (["--h", "0.5"], "h", 0.5),
    (["--N", "20"], "N", 20),
])
def test_flags_override_fields(capsys, flags, field, expected):
    code, out, err = _run(capsys, PAPER, "--n-e", "3", "--N-e", "3", *flags)
    assert code == 0, err
    data = json.loads(out)
    prob = optnav.paper_problem(**{field: expected})
    ref = optnav.solve_discrete(prob, 3, 3, method="brute")
    assert math.isclose(data["value"], ref.value, rel_tol=1e-12)
    assert len(data["distance"]) == prob.N + 1
    assert data["risk"] <= prob.eps * (1 + 1e-9)


def test_label_cap_flag_brackets(capsys):
    """A work limit (labels), so the result is the same on a busy machine."""
    code, out, err = _run(capsys, PAPER, "--n-e", "6", "--N-e", "6", "--max-labels", "10")
    assert code == 0, err
    data = json.loads(out)
    assert data["status"] == "bracketed"
    assert data["upper_bound"] >= data["value"]


def test_every_registered_method_plans(capsys):
    """``--method`` reaches every method of the registry through ``optnav.solve``."""
    for name, entry in optnav.METHODS.items():
        klass = ["--n-e", "2", "--N-e", "2"] if entry.family == "discrete" else []
        argv = [PAPER, "--method", name, *klass, "--N", "10"]
        code, out, err = _run(capsys, *argv)
        assert code == 0, (name, err)
        data = json.loads(out)
        assert data["method"] == name and data["feasible"]
        if entry.family == "discrete":
            assert data["n_e"] == 2 and data["N_e"] == 2


def test_unknown_method_lists_every_registered_one(capsys):
    code, out, err = _run(capsys, PAPER, "--method", "foo")
    assert code == 2 and out == ""
    for name in optnav.METHODS:
        assert repr(name) in err


@pytest.mark.parametrize("argv, option", [
    (["--method", "brute", "--max-labels", "10"], "max_labels"),
    (["--method", "continuous", "--n-e", "3"], "n_e"),
    (["--method", "continuous", "--N-e", "3"], "N_e"),
    (["--method", "exact", "--tol", "1e-3"], "tol"),
])
def test_option_the_method_does_not_take_is_refused(capsys, argv, option):
    code, out, err = _run(capsys, PAPER, *argv)
    assert code == 2 and out == ""
    assert option in err and "is not an option of method" in err


def test_plan_json_carries_version_and_inputs(capsys):
    code, out, _ = _run(capsys, PAPER, "--N", "10", "--eps", "0.5", "--n-e", "2", "--N-e", "2",
                        "--method", "brute")
    assert code == 2  # infeasible: nothing on stdout
    code, out, err = _run(capsys, PAPER, "--N", "10", "--method", "brute")
    assert code == 0, err
    data = json.loads(out)
    assert data["optnav_version"] == optnav.__version__ and data["command"] == "plan"
    assert data["inputs"]["problem"] == PAPER and data["inputs"]["N"] == 10
    assert data["inputs"]["method"] == "brute"


@pytest.mark.parametrize("argv, pattern", [
    (["--eps", "0.5"], r"infeasible.*smallest achievable risk is 0\.87454754\d*; choose eps >= 0\.8745"),
    (["--d0", "5"], r"d0 must be >= D1"),
    (["--n-e", "0"], r"n_e must be >= 1"),
    (["--method", "dijkstra"], r"method must be one of"),
    (["--method", "brute", "--n-e", "10", "--N-e", "10"], r"1\.668e\+13 candidate profiles exceed"),
    (["--eps", "-1"], r"eps must be > 0"),
])
def test_errors_are_one_line(capsys, argv, pattern):
    import re

    code, out, err = _run(capsys, PAPER, *argv)
    assert code != 0
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("optnav plan: error:")
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err


def test_missing_and_bad_files(capsys, tmp_path):
    code, _, err = _run(capsys, str(tmp_path / "none.toml"))
    assert code != 0 and "does not exist" in err and "Traceback" not in err
    bad = tmp_path / "bad.toml"
    bad.write_text("d0 = 50.0\nT = \n")
    code, _, err = _run(capsys, str(bad))
    assert code != 0 and "not valid TOML" in err and len(err.strip().splitlines()) == 1
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(Path(PAPER).read_text().replace("eps = 0.95", "eps = 0.95\nspeed = 2.0", 1))
    code, _, err = _run(capsys, str(unknown))
    assert code != 0 and "speed is not a DistanceProblem field" in err


def test_installed_script_subprocess():
    exe = shutil.which("optnav")
    cmd = [exe] if exe else [sys.executable, "-m", "optnav"]
    res = subprocess.run(
        [*cmd, "plan", PAPER, "--n-e", "5", "--N-e", "5", "--method", "exact", "--json"],
        capture_output=True, text=True, check=False,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert KEYS <= set(data)
    assert abs(data["value"] - 0.9484233723) < 1e-10
    bad = subprocess.run([*cmd, "plan", PAPER, "--eps", "0.5"], capture_output=True, text=True,
                         check=False)
    assert bad.returncode != 0 and bad.stdout == ""
    assert "choose eps >=" in bad.stderr and "Traceback" not in bad.stderr


# -- bad input on every command ------------------------------------------------------------
#: (id, argv, text the one stderr line must contain); ``{tmp}`` is the test's folder (holding
#: ``bad.toml``, ``unknown.toml`` and the ``out`` folder), ``{ex}`` the paper example.
CLI_CASES: list[tuple[str, list[str], str]] = [
    ("plan missing file", ["plan", "{tmp}/missing.toml"], "does not exist"),
    ("plan malformed", ["plan", "{tmp}/bad.toml"], "is not valid TOML"),
    ("plan unknown key", ["plan", "{tmp}/unknown.toml"], "colour"),
    ("plan d0 nan", ["plan", "{ex}", "--d0", "nan"], "d0 must be finite"),
    ("plan d0 inf", ["plan", "{ex}", "--d0", "inf"], "d0 must be finite"),
    ("plan T zero", ["plan", "{ex}", "--T", "0"], "T must be > 0"),
    ("plan h negative", ["plan", "{ex}", "--h", "-0.3"], "h must be > 0"),
    ("plan D1 >= D2", ["plan", "{ex}", "--D1", "200", "--d0", "250"], "D1 must be < D2"),
    ("plan d0 < D1", ["plan", "{ex}", "--d0", "5"], "d0 must be >= D1"),
    ("plan eps zero", ["plan", "{ex}", "--eps", "0"], "eps must be > 0"),
    ("plan eps infeasible", ["plan", "{ex}", "--eps", "1e-9", "--n-e", "2", "--N-e", "2"], "choose eps >="),
    ("plan n_e zero", ["plan", "{ex}", "--n-e", "0"], "n_e must be >= 1"),
    ("plan N_e zero", ["plan", "{ex}", "--N-e", "0"], "N_e must be >= 1"),
    ("plan n_e float", ["plan", "{ex}", "--n-e", "2.5"], "invalid int value"),
    ("plan N float", ["plan", "{ex}", "--N", "2.5"], "invalid int value"),
    (
        "plan absurd brute",
        ["plan", "{ex}", "--method", "brute", "--n-e", "1000000", "--N-e", "1000000"],
        "exceed",
    ),
    ("plan absurd exact", ["plan", "{ex}", "--n-e", "100000", "--N-e", "100000"], "exceed"),
    ("plan absurd N", ["plan", "{ex}", "--N", "100000000000"], "exceed"),
    ("plan unknown method", ["plan", "{ex}", "--method", "magic"], "method"),
    (
        "plan max candidates",
        ["plan", "{ex}", "--method", "brute", "--max-candidates", "-1"],
        "max_candidates",
    ),
    ("plan time limit nan", ["plan", "{ex}", "--time-limit", "nan"], "time_limit"),
    ("plan no file", ["plan"], "required"),
    ("unknown command", ["teleport"], "invalid choice"),
    ("simulate scenario 4", ["simulate", "--out", "{tmp}/out", "--scenario", "4"], "invalid choice"),
    ("simulate dt zero", ["simulate", "--out", "{tmp}/out", "--dt", "0"], "dt"),
    ("simulate dt nan", ["simulate", "--out", "{tmp}/out", "--dt", "nan"], "dt"),
    ("simulate K zero", ["simulate", "--out", "{tmp}/out", "--K", "0"], "K"),
    ("simulate eps policy", ["simulate", "--out", "{tmp}/out", "--eps-policy", "bogus"], "eps_policy"),
    ("simulate eps nan", ["simulate", "--out", "{tmp}/out", "--eps-policy", "fixed:nan"], "eps"),
    ("simulate n_e zero", ["simulate", "--out", "{tmp}/out", "--n-e", "0"], "n_e"),
    ("simulate p > 1", ["simulate", "--out", "{tmp}/out", "--p", "2"], "p must be"),
    ("simulate method", ["simulate", "--out", "{tmp}/out", "--method", "magic"], "--method"),
    ("reproduce method", ["reproduce", "--out", "{tmp}/out", "--method", "magic"], "--method"),
    ("simulate no out", ["simulate"], "required"),
    ("reproduce dt zero", ["reproduce", "--out", "{tmp}/out", "--dt", "0"], "dt"),
    ("reproduce K zero", ["reproduce", "--out", "{tmp}/out", "--K", "0"], "K"),
    ("reproduce eps policy", ["reproduce", "--out", "{tmp}/out", "--eps-policy", "x"], "eps_policy"),
    ("converge missing file", ["converge", "{tmp}/missing.toml", "--out", "{tmp}/out"], "does not exist"),
    ("converge n_e zero", ["converge", "{ex}", "--n-e", "0", "--out", "{tmp}/out"], "n-e"),
    ("converge n_e words", ["converge", "{ex}", "--n-e", "a,b", "--out", "{tmp}/out"], "n-e"),
    ("converge eps nan", ["converge", "{ex}", "--eps", "nan", "--out", "{tmp}/out"], "eps must be finite"),
    (
        "converge time limit nan",
        ["converge", "{ex}", "--time-limit", "nan", "--out", "{tmp}/out"],
        "time-limit",
    ),
    (
        "sweep missing problem",
        ["sweep", "grid", "--problem", "{tmp}/missing.toml", "--out", "{tmp}/out", "--scheduler", "serial"],
        "does not exist",
    ),
    ("sweep n_e zero", ["sweep", "grid", "--n-e", "0", "--out", "{tmp}/out", "--scheduler", "serial"], "n-e"),
    (
        "sweep runs negative",
        ["sweep", "scenario", "--runs", "-1", "--out", "{tmp}/out", "--scheduler", "serial"],
        "runs",
    ),
    (
        "sweep eps nan",
        ["sweep", "grid", "--eps", "nan", "--out", "{tmp}/out", "--scheduler", "serial"],
        "eps",
    ),
    ("sweep workers zero", ["sweep", "grid", "--workers", "0", "--out", "{tmp}/out"], "workers"),
    (
        "sweep batch zero",
        ["sweep", "scenario", "--batch-size", "0", "--out", "{tmp}/out", "--scheduler", "serial"],
        "batch_size",
    ),
    (
        "sweep scenario 9",
        [
            "sweep",
            "scenario",
            "--scenarios",
            "9",
            "--out",
            "{tmp}/out",
            "--scheduler",
            "serial",
            "--no-progress",
        ],
        "scenario",
    ),
    ("plan continuous tol nan", ["plan", "{ex}", "--method", "continuous", "--tol", "nan"], "tol"),
    ("plan continuous tol zero", ["plan", "{ex}", "--method", "continuous", "--tol", "0"], "tol"),
    ("bench unknown", ["bench", "--only", "nosuch", "--out", "{tmp}/out", "--no-readme"], "nosuch"),
    # check before computing: --out, names, inputs (issue 12)
    ("plan fifo", ["plan", "{tmp}/fifo.toml"], "not a regular file"),
    ("plan dev zero", ["plan", "/dev/zero"], "not a regular file"),
    ("simulate out is a file", ["simulate", "--out", "{tmp}/afile", "--K", "1"], "is an existing file"),
    ("simulate out under a file", ["simulate", "--out", "{tmp}/afile/run"], "is a file"),
    ("simulate out unwritable", ["simulate", "--out", "/proc/optnav-run"], "cannot be written"),
    ("simulate out foreign", ["simulate", "--out", "{tmp}"], "without an optnav"),
    ("reproduce out is a file", ["reproduce", "--out", "{tmp}/afile"], "is an existing file"),
    ("converge out is a file", ["converge", "{ex}", "--out", "{tmp}/afile"], "is an existing file"),
    ("converge name escapes", ["converge", "{ex}", "--out", "{tmp}/out", "--name", "../x"], "--name"),
    ("converge name absolute", ["converge", "{ex}", "--out", "{tmp}/out", "--name", "/etc/x"], "--name"),
    ("converge brute labels", ["converge", "{ex}", "--method", "brute", "--max-labels", "3"], "--max-labels"),
    ("converge exact candidates", ["converge", "{ex}", "--max-candidates", "9"], "--max-candidates"),
    ("converge continuous", ["converge", "{ex}", "--method", "continuous"], "--method"),
    ("sweep time limit zero", ["sweep", "grid", "--time-limit", "0", "--out", "{tmp}/out"], "--time-limit"),
    ("sweep scheduler words", ["sweep", "grid", "--scheduler", "foo bar", "--out", "{tmp}/out"], "scheduler"),
    ("sweep out a file", ["sweep", "grid", "--scheduler", "serial", "--out", "{tmp}/afile"], "existing file"),
    ("sweep out unwritable", ["sweep", "grid", "--scheduler", "serial", "--out", "/proc/g.csv"], "cannot be"),
    ("sweep grid runs", ["sweep", "grid", "--runs", "3", "--out", "{tmp}/out"], "--runs"),
    ("sweep scenario eps", ["sweep", "scenario", "--eps", "1", "--out", "{tmp}/out"], "--eps"),
    ("sweep scenario method", ["sweep", "scenario", "--method", "brute", "--out", "{tmp}/out"], "--method"),
    ("sweep workers serial", ["sweep", "grid", "--workers", "2", "--scheduler", "serial"], "--workers"),
    ("sweep brute labels", ["sweep", "grid", "--method", "brute", "--max-labels", "1"], "--max-labels"),
    ("sweep continuous", ["sweep", "grid", "--method", "continuous", "--out", "{tmp}/out"], "--method"),
    ("sweep resume other", ["sweep", "grid", "--resume", "--scheduler", "serial", "--out", "{tmp}/j.csv"],
     "journal of a different sweep"),
    ("sweep task timeout", ["sweep", "grid", "--task-timeout", "-1", "--out", "{tmp}/out"], "task_timeout"),
    (
        "sweep scenario 9 with progress",
        ["sweep", "scenario", "--scenarios", "9", "--out", "{tmp}/out", "--scheduler", "serial"],
        "scenario",
    ),
]

@pytest.mark.parametrize("argv, match", [pytest.param(a, m, id=n) for n, a, m in CLI_CASES])
def test_cli_bad_input_exits_nonzero_with_one_line(tmp_path, capsys, argv, match):
    from optnav.cli import main

    _toml(tmp_path, "d0 = [\n", "bad.toml")
    _toml(tmp_path, GOOD + "colour = 1\n", "unknown.toml")
    _toml(tmp_path, "", "afile")
    (tmp_path / "j.csv.partial.jsonl").write_text('{"journal": "optnav sweep", "fingerprint": "other"}\n')
    os.mkfifo(tmp_path / "fifo.toml")
    argv = [a.format(tmp=tmp_path, ex=EXAMPLE) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code not in (0, None), f"exit code {code}, stderr {captured.err!r}"
    assert len(lines) == 1, f"expected one line on stderr, got {lines!r}"
    assert "internal error" not in lines[0] and "Traceback" not in lines[0], lines[0]
    assert match in lines[0], f"{match!r} not in {lines[0]!r}"
    out = tmp_path / "out"
    written = [p for p in out.rglob("*") if p.is_file()] if out.exists() else []
    assert not written, f"bad input still wrote {written}"


def test_cli_real_process_exit_code_and_stderr(tmp_path):
    """The installed entry point: exit status 2 and exactly one stderr line, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "optnav", "plan", str(EXAMPLE), "--eps", "-1"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "eps must be > 0" in proc.stderr
    assert proc.stdout == ""
