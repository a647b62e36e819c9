"""TOML problem files and atomic output."""

from __future__ import annotations

import pytest

import optnav
from optnav.io import atomic_write, load_problem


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
