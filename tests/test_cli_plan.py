"""``optnav plan``: one JSON object on stdout; flags override the file; clean one-line errors."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import optnav
from optnav.cli import main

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
        argv = [PAPER, "--method", name, "--n-e", "2", "--N-e", "2", "--N", "10"]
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


def test_option_the_method_does_not_take_is_refused(capsys):
    code, _, err = _run(capsys, PAPER, "--method", "brute", "--max-labels", "10")
    assert code == 2
    assert "max_labels" in err and "is not an option of method 'brute'" in err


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
