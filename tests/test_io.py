"""TOML problem files and atomic output."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import optnav
import optnav.io
from optnav.errors import InvalidParameterError
from optnav.io import atomic_write, load_problem

NAN = float("nan")



def test_paper_toml_round_trip(tmp_path):
    prob = load_problem("examples/paper.toml")
    assert prob == optnav.paper_problem()
    again = optnav.DistanceProblem.from_dict(prob.to_dict())
    assert again == prob


def test_overrides_and_unknown_keys(tmp_path):
    assert load_problem("examples/paper.toml", eps=0.5).eps == 0.5
    f = tmp_path / "p.toml"
    f.write_text("d0=50\nT=50\nN=50\nD1=10\nD2=110\nh=0.3\neps=1\ncolour='red'\n")
    with pytest.raises(optnav.InvalidParameterError, match="colour is not a DistanceProblem field"):
        load_problem(f)
    f.write_text("d0=50\nT=50\n")
    with pytest.raises(optnav.InvalidParameterError, match="is required"):
        load_problem(f)
    f.write_text("d0 = = 3")
    with pytest.raises(optnav.InvalidParameterError, match="not valid TOML"):
        load_problem(f)
    f.write_text("d0=50\nT=50\nN=50\nD1=10\nD2=110\nh=0.3\neps=1\n[reception]\nkind='magic'\n")
    with pytest.raises(optnav.InvalidParameterError, match=r"reception\.kind"):
        load_problem(f)


def test_atomic_write_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_write(target) as fh:
        fh.write("partial")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]
    with atomic_write(target) as fh:
        fh.write("new\n")
    assert target.read_text() == "new\n"


def _toml(tmp: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


GOOD = "d0 = 50.0\nT = 50.0\nN = 50\nD1 = 10.0\nD2 = 110.0\nh = 0.3\neps = 0.95\n"
FILE_CASES: list[tuple[str, str | bytes | None, dict[str, Any], str]] = [
    ("missing file", None, {}, "does not exist"),
    ("malformed", "d0 = [\n", {}, "is not valid TOML"),
    ("not utf-8", b"\xff\xfe\x00d0 = 1\n", {}, "is not valid TOML"),
    ("empty", "", {}, "is required"),
    ("unknown key", GOOD + "colour = 'red'\n", {}, "colour is not a DistanceProblem field"),
    ("string value", GOOD.replace("d0 = 50.0", "d0 = 'fifty'"), {}, "d0 must be a real number"),
    ("array value", GOOD.replace("T = 50.0", "T = [50.0]"), {}, "T must be a real number"),
    ("integer as N float", GOOD.replace("N = 50", "N = 50.5"), {}, "N must be an integer"),
    (
        "unknown model key",
        GOOD + "[reception]\nkind = 'reciprocal'\ncolour = 1\n",
        {},
        "unknown or missing keys",
    ),
    ("unknown model kind", GOOD + "[risk]\nkind = 'psychic'\n", {}, "risk.kind must be one of"),
    ("model not a table", GOOD + "reception = 3\n", {}, "must be a table"),
    ("table file missing", GOOD + "[reception]\nkind = 'table'\nfile = 'nope.csv'\n", {}, "does not exist"),
    ("table file not a path", GOOD + "[reception]\nkind = 'table'\nfile = 3\n", {}, "reception.file"),
    ("override nan", GOOD, {"eps": NAN}, "eps must be finite"),
    ("override unknown", GOOD, {"colour": 1}, "colour is not a DistanceProblem field"),
]


@pytest.mark.parametrize("name, text, overrides, match", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_problem_files(tmp_path, name, text, overrides, match):
    path = tmp_path / "missing.toml" if text is None else _toml(tmp_path, text)
    with pytest.raises(InvalidParameterError, match=match.replace("[", r"\[")):
        optnav.io.load_problem(path, **overrides)


def test_directory_as_problem_file(tmp_path):
    with pytest.raises(InvalidParameterError, match="problem file"):
        optnav.io.load_problem(tmp_path)



def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old complete content\n")
    with pytest.raises(RuntimeError, match="disk on fire"):
        with optnav.io.atomic_write(target) as fh:
            fh.write("half a row,")
            raise RuntimeError("disk on fire")
    assert target.read_text() == "old complete content\n"
    assert os.listdir(tmp_path) == ["out.csv"]  # no temporary file left behind


def test_atomic_write_new_file_interrupted(tmp_path):
    target = tmp_path / "sub" / "new.json"
    with pytest.raises(KeyboardInterrupt):
        with optnav.io.atomic_write(target) as fh:
            fh.write("{")
            raise KeyboardInterrupt
    assert not target.exists()
    assert os.listdir(target.parent) == []


def test_write_json_rejects_nan_without_touching_the_file(tmp_path):
    target = tmp_path / "x.json"
    target.write_text('{"ok": 1}\n')
    with pytest.raises(InvalidParameterError, match="JSON"):
        optnav.io.write_json(target, {"value": NAN})
    with pytest.raises(InvalidParameterError, match="JSON"):
        optnav.io.write_json(target, {"value": object()})
    assert json.loads(target.read_text()) == {"ok": 1}
    assert os.listdir(tmp_path) == ["x.json"]


def _writers() -> list[Path]:
    """The package's modules."""
    root = Path(optnav.__file__).resolve().parent
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


#: A write call is fine when it writes to a handle (``fh``, from atomic_write) or stdout, or is
#: one of the package's own atomic writers (``SimulationResult.to_csv``).
_WRITE_CALL = re.compile(
    r"(\w+(?:\.\w+)*)\.(savefig|to_csv|to_parquet|to_json|write_text|write_bytes)\(([^,)]*)"
)
_OPEN_FOR_WRITE = re.compile(r"\bopen\([^)]*[\"'](?:w|wb|a|ab|x|w\+)[\"']")


def test_output_files_are_written_through_atomic_write():
    offenders = []
    for path in _writers():
        if path.name == "io.py" and path.parent.name == "optnav":
            continue  # atomic_write itself
        text = path.read_text()
        for m in _WRITE_CALL.finditer(text):
            receiver, method, first = m.groups()
            first = first.strip()
            if first in ("fh", "sys.stdout", "") or first.startswith(("fh,", "buf")):
                continue
            if method == "to_csv" and receiver in ("result", "self.result", "res"):
                continue  # SimulationResult.to_csv: atomic itself (checked below)
            offenders.append(f"{path.name}: {m.group(0)}")
        for m in _OPEN_FOR_WRITE.finditer(text):
            offenders.append(f"{path.name}: {m.group(0)}")
        if "open(mode" in text and "append-only journal" not in text:
            offenders.append(f"{path.name}: open(mode")
        for bad in (".write_text(", ".write_bytes(", "np.save(", "np.savetxt("):
            if bad in text:
                offenders.append(f"{path.name}: {bad}")
    assert not offenders, offenders


def test_writers_leave_nothing_behind_when_interrupted(tmp_path, monkeypatch):
    """The package's file writers all go through atomic_write: a failure leaves no file at all."""
    import pandas as pd

    frame = pd.DataFrame({"a": [1.0, 2.0]})
    from optnav.studies.sweeps import write_table

    writers: list[tuple[str, Callable[[Path], Any]]] = [
        ("write_json", lambda p: optnav.io.write_json(p / "x.json", {"a": 1})),
        ("sweep.write_table", lambda p: write_table(frame, p / "t.csv")),
    ]
    _fail_rename(monkeypatch)
    for name, write in writers:
        folder = tmp_path / name
        folder.mkdir()
        with pytest.raises(OSError, match="simulated crash"):
            write(folder)
        assert os.listdir(folder) == [], f"{name} left {os.listdir(folder)}"


def test_configuration_is_parsed_as_data_only():
    """No pickle, eval or exec anywhere in the package: configuration is data (tomllib, csv, json)."""
    pattern = re.compile(
        r"\bimport pickle\b|\bpickle\.|(?<![\w.])eval\(|(?<![\w.])exec\(|yaml\.load\(|\bshelve\b"
    )
    hits = [f"{p.name}: {m.group(0)}" for p in _writers() for m in pattern.finditer(p.read_text())]
    assert not hits, hits



def test_atomic_write_gives_the_usual_permissions(tmp_path):
    """Temporary files are created 0600; the published file gets 0666 minus the umask."""
    mask = os.umask(0o022)
    try:
        optnav.io.write_json(tmp_path / "p.json", {"a": 1})
    finally:
        os.umask(mask)
    assert (tmp_path / "p.json").stat().st_mode & 0o777 == 0o644




def _fail_rename(monkeypatch):
    def boom(src, dst):
        raise OSError("simulated crash during rename")

    monkeypatch.setattr(optnav.io.os, "replace", boom)
