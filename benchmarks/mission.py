"""Mission-level budget benchmark (issue 11): Scenario I planned window by window against jointly.

For both planners (the discrete class (5,5) through ``"exact"``, and ``"continuous"``) it runs
Scenario I (seed 0, noise-free, the paper's open loop unless noted) with

* the default greedy budget ``fraction:0.5``;
* ``JointBudget(total)`` (:mod:`optnav.simulation.mission`) with ``total`` the risk the greedy
  run of each planner realised (the same total risk), once solved and re-solved every window;
* the greedy even split ``MissionBudget(total)`` of the same total;
* the joint budget with the closed loop on.

Rows of ``mission.csv``: budget, planner, total, expected messages NL1+NL2, realised risk,
windows over eps and the worst realised/eps, min distance, seconds. This is the table of
docs/simulation.md section 13. ``--quick``: two windows (``K = 2``), seconds.

Usage: ``python -m benchmarks.mission [--quick] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks import DEFAULT_OUT, write_rows


def _one(planner: str, budget: Any, label: str, overrides: dict[str, Any]) -> dict[str, Any]:
    import optnav

    t0 = time.perf_counter()
    s = optnav.simulate(optnav.scenario(1, eps_policy=budget, **overrides), 0, planner=planner).summary()
    return {
        "budget": label,
        "planner": planner,
        "closed_loop": overrides.get("closed_loop") is not None,
        "messages_expected_nl1_nl2": s["messages_expected_nl1_nl2"],
        "risk_realised": sum(w["risk_realised"] for w in s["windows"]),
        "windows_over_eps": s["windows_over_eps"],
        "risk_ratio_max": s["risk_ratio_max"],
        "min_distance": s["min_distance"],
        "seconds": time.perf_counter() - t0,
    }


def run(out: Path, quick: bool = False) -> list[dict[str, Any]]:
    """Every configuration for both planners; writes ``mission.csv``/``.json`` under ``out / "mission"``."""
    from optnav.simulation.budget import MissionBudget
    from optnav.simulation.feedback import ClosedLoopConfig
    from optnav.simulation.mission import JointBudget

    base: dict[str, Any] = {"K": 2} if quick else {}
    rows: list[dict[str, Any]] = []
    for planner in ("exact", "continuous"):
        greedy = _one(planner, "fraction:0.5", "fraction:0.5 (greedy)", base)
        total = greedy["risk_realised"]
        rows.append(greedy)
        rows.append(_one(planner, JointBudget(total), "joint (own greedy total)", base))
        rows.append(_one(planner, JointBudget(total, replan=True), "joint, replan (own greedy total)", base))
        rows.append(_one(planner, MissionBudget(total), "mission even split (own greedy total)", base))
        rows.append(_one(planner, JointBudget(total), "joint (own greedy total), closed loop",
                         {**base, "closed_loop": ClosedLoopConfig()}))
        for r in rows[-5:]:
            r["total"] = total
            print(r, file=sys.stderr)
    folder = out / ("mission_quick" if quick else "mission")
    folder.mkdir(parents=True, exist_ok=True)
    write_rows(folder, "mission", rows, meta={"scenario": 1, "seed": 0, "quick": quick})
    return rows


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m benchmarks.mission [--quick] [--out DIR]``."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--quick", action="store_true", help="two windows (seconds)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    for r in run(args.out, quick=args.quick):
        print(r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
