"""``optnav simulate --scenario K --out DIR``: one closed-loop run, its table, summary and figures."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from optnav.cli import add_method_argument, check_method, progress_enabled, provenance, run_folder
from optnav.solvers.registry import METHODS

#: Flags overriding scenario fields (flag dest -> field, type).
FIELD_FLAGS: dict[str, type] = {
    "dt": float,
    "K": int,
    "T": float,
    "t0": float,
    "record_dt": float,
    "boundary_layer": float,
    "p": float,
    "rate_margin": float,
    "noise_period": float,
    "distance_feedback": float,
}


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """Planner, seed and scenario-override flags shared by ``simulate`` and ``reproduce``."""
    p.add_argument("--seed", type=int, default=0, help="seed of the noise and message draws (default 0)")
    add_method_argument(p, default="exact", help=f"any method: {' | '.join(METHODS)} (default exact)",
                        old_names=("--planner",))
    p.add_argument("--n-e", dest="n_e", type=int, default=5, help="rate resolution n_e (default 5)")
    p.add_argument("--N-e", dest="N_e", type=int, default=5, help="number of rate intervals N_e (default 5)")
    p.add_argument("--dt", type=float, default=None, help="integrator step, s (default 0.01)")
    p.add_argument("--K", type=int, default=None, help="number of windows (default 10)")
    p.add_argument(
        "--eps-policy",
        dest="eps_policy",
        default=None,
        help=("fixed:EPS | fraction:F | mission:TOTAL (even split) | joint:TOTAL (one plan over all "
              "windows) (default fraction:0.5 open loop, mission:27.485 closed loop)"),
    )


def overrides_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Scenario field overrides given on the command line."""
    out: dict[str, Any] = {}
    for name in FIELD_FLAGS:
        value = getattr(args, name, None)
        if value is not None:
            out[name] = value
    if getattr(args, "eps_policy", None) is not None:
        out["eps_policy"] = args.eps_policy
    return out


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``simulate`` sub-command to ``sub``."""
    p = sub.add_parser("simulate", help="simulate one scenario of the paper (closed loop, NL1/NL2)")
    p.add_argument("--scenario", type=int, default=1, choices=(1, 2, 3), help="paper scenario (default 1)")
    p.add_argument("--out", required=True, help="output folder (timeseries.csv, summary.json, PNGs)")
    add_run_arguments(p)
    p.add_argument("--record-dt", dest="record_dt", type=float, default=None, help="table row spacing, s")
    p.add_argument(
        "--boundary-layer",
        dest="boundary_layer",
        type=float,
        default=None,
        help="sign-law boundary layer, rad (default 0: the paper's chattering sign law)",
    )
    p.add_argument("--p", type=float, default=None, help="transmit probability (default 1)")
    p.add_argument("--speed-feasible", action="store_true", help="plan with the speed rate bound")
    p.add_argument(
        "--rate-margin",
        dest="rate_margin",
        type=float,
        default=None,
        help="speed reserve of the rate bound, m/s",
    )
    p.add_argument(
        "--a-max",
        dest="a_max",
        type=float,
        default=None,
        help="enable acceleration-limited tracking with this |dv/dt| bound, m/s^2",
    )
    p.add_argument(
        "--noise-period",
        dest="noise_period",
        type=float,
        default=None,
        help="hold each white-noise sample this many seconds (default: drawn every step; docs/simulation.md)",
    )
    p.add_argument(
        "--distance-feedback",
        dest="distance_feedback",
        type=float,
        default=None,
        help="gain k (1/s) of the optional NL2 correction e + k (D - d) (default 0)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    p.set_defaults(func=run, T=None, t0=None)


#: Runs with more integrator steps than this report their progress (on a terminal).
PROGRESS_STEPS = 200_000


def _progress(args: argparse.Namespace, config: Any) -> Any:
    """A progress printer for long runs on a terminal (``None`` otherwise, or with ``-q``)."""
    if config.duration / config.dt <= PROGRESS_STEPS or not progress_enabled(args):
        return None

    def say(fraction: float) -> None:
        print(f"optnav simulate: {100 * fraction:5.1f} %", file=sys.stderr, flush=True)

    return say


def run(args: argparse.Namespace) -> int:
    """Simulate the scenario, write its outputs and print a brief JSON summary."""
    from optnav.navigation.tracking import TrackingConfig
    from optnav.report import write_outputs
    from optnav.simulation.closed_loop import simulate
    from optnav.simulation.scenarios import scenario

    overrides = overrides_from_args(args)
    if args.speed_feasible:
        overrides["speed_feasible"] = True
    if args.a_max is not None:
        overrides["tracking"] = TrackingConfig(a_max=args.a_max)
    check_method(args.method)
    config = scenario(args.scenario, **overrides)
    with run_folder(args) as staged:
        say = _progress(args, config)
        result = simulate(config, args.seed, planner=args.method, n_e=args.n_e, N_e=args.N_e, progress=say)
        written = write_outputs(result, staged.path, figures=not args.no_figures)
    s = result.summary()
    brief = {
        k: s[k]
        for k in (
            "scenario",
            "planner",
            "messages_expected_nl1_nl2",
            "messages_expected_nl1",
            "min_distance",
            "max_abs_rate",
            "time_saturated",
            "tracking_error_max",
            "seconds",
        )
    }
    brief["files"] = sorted(str(staged.published(p)) for p in written.values())
    brief.update(provenance(args))
    json.dump(brief, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0
