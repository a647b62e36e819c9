"""Minimal reproducers of the wide fuzz's defects, and the findings file others read.

:func:`minimise` shrinks a failing case greedily (smaller ``N`` and class, the paper's models,
round numbers) while the same defect category persists, re-running the solver in a worker
process with the campaign's kill times (a hang is a hang here too). :func:`findings` turns a
journal into one entry per distinct defect signature: a one-line Python reproducer, what was
observed and what is expected; ``python -m benchmarks.fuzz_wide_minimise JOURNAL... --md FILE
--json FILE`` writes them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import optnav
from benchmarks.fuzz_wide import (
    EXPECTED,
    UNIT_CHANGES,
    category,
    compare_units,
    execute,
    options_for,
    read_journal,
    run_method,
)
from benchmarks.fuzz_wide_cases import build_problem, unit_copy

#: Category of a defect (or "deadline_overruns_wall_clock_only", which is the load) to hunt.
IGNORED = ("deadline_overruns_wall_clock_only", "hangs_wall_clock_only")


def _stage_parts(stage: str) -> tuple[str, str | None]:
    """``"exact@len*1e3:check"`` -> ``("exact", "len*1e3")``."""
    head = stage.split(":")[0]
    method, _, label = head.partition("@")
    return method.split("~")[0], label or None


def _probe(case: dict[str, Any], methods: list[str], send: Any) -> list[dict[str, Any]]:
    """Worker side of a probe: the case's ``probe`` method (and unit copy), records with category."""
    method, label = case["probe"]
    problem = build_problem(case)
    rec, _ = run_method(problem, method, case, send)
    out = [rec]
    if label is not None:
        m, s = next((u[1], u[2]) for u in UNIT_CHANGES if u[0] == label)
        copy = unit_copy(case, label, m, s)
        crec, _ = run_method(build_problem(copy), method, copy, send, f"{method}@{label}")
        out += [crec, compare_units(rec, crec, optnav.METHODS[method].family, s)]
    from benchmarks.fuzz_wide import overrun

    out += [r for r in (overrun(x) for x in list(out)) if r]
    return out


def _categories(records: list[dict[str, Any]]) -> set[str]:
    return {c for c in (category(r["outcome"]) for r in records) if c}


def probe_many(cases: list[dict[str, Any]]) -> list[set[str]]:
    """The defect categories of each case (run in one worker process with the campaign's kills)."""
    results: dict[int, set[str]] = {}

    def on_result(case: dict[str, Any], records: list[dict[str, Any]]) -> None:
        results[case["_probe_id"]] = _categories(records)

    tagged = [{**c, "_probe_id": i} for i, c in enumerate(cases)]
    methods = sorted({c["probe"][0] for c in cases})
    execute(tagged, methods, case_fn=_probe, warm=False, on_result=on_result)
    return [results.get(i, set()) for i in range(len(cases))]


def _round(x: float) -> float:
    return float(f"{x:.3g}") if math.isfinite(x) and x != 0 else x


def _candidates(case: dict[str, Any]) -> list[dict[str, Any]]:
    """Simpler variants of ``case``, simplest first."""
    f = case["fields"]
    out = []
    for n in (1, 2, 5, 10):
        if n < f["N"]:
            out.append({**case, "fields": {**f, "N": n}})
    for ne, Ne in ((1, 1), (2, 1), (1, 2), (2, 2), (3, 3)):
        if (ne, Ne) < (case["n_e"], case["N_e"]) and ne <= case["n_e"] and Ne <= case["N_e"]:
            out.append({**case, "n_e": ne, "N_e": Ne})
    if case["reception"]["kind"] != "reciprocal" or case["reception"].get("offset") != max(1.0, f["D1"]):
        out.append({**case, "reception": {"kind": "reciprocal", "offset": max(1.0, _round(f["D1"]))}})
    if case["risk"] != {"kind": "reciprocal", "scale": _round(f["D1"])}:
        out.append({**case, "risk": {"kind": "reciprocal", "scale": _round(f["D1"])}})
    for key in ("T", "h", "eps", "D2"):
        if _round(f[key]) != f[key]:
            out.append({**case, "fields": {**f, key: _round(f[key])}})
    if abs(f["d0"] - f["D1"]) <= 1e-9 * f["D1"] and (_round(f["D1"]) != f["D1"] or f["d0"] != f["D1"]):
        out.append({**case, "fields": {**f, "d0": _round(f["D1"]), "D1": _round(f["D1"])}})  # d0 at D1
    else:
        for key in ("d0", "D1"):
            if _round(f[key]) != f[key]:
                out.append({**case, "fields": {**f, key: _round(f[key])}})
    for role in ("reception", "risk"):
        spec = case[role]
        if spec["kind"] == "table" and len(spec["distance"]) > 2:
            half = {**spec, "distance": spec["distance"][::2], "value": spec["value"][::2]}
            out.append({**case, role: half})
        rounded = {k: _round(v) if isinstance(v, float) else v for k, v in spec.items()}
        if rounded != spec:
            out.append({**case, role: rounded})
    return out


def minimise(case: dict[str, Any], stage: str, want: str, *, rounds: int = 8) -> dict[str, Any]:
    """A simpler case with the same defect category ``want`` at ``stage`` (greedy, by batches)."""
    method, label = _stage_parts(stage)
    best = {**case, "probe": (method, label), "units": None}
    for _ in range(rounds):
        cands = _candidates(best)
        if not cands:
            break
        found = probe_many(cands)
        keep = next((c for c, cats in zip(cands, found, strict=True) if want in cats), None)
        if keep is None:
            break
        best = keep
        # keep shrinking along the same path first: one accepted variant per batch
    best.pop("_probe_id", None)
    return best


def one_line(case: dict[str, Any], method: str, label: str | None) -> str:
    """One line of Python that reproduces ``case`` with ``method`` (and unit change ``label``)."""
    from benchmarks import json_clean

    spec = json_clean({k: case[k] for k in ("fields", "reception", "risk")})
    src = f"build_problem({spec!r})"
    if label is not None:
        m, s = next((u[1], u[2]) for u in UNIT_CHANGES if u[0] == label)
        src = f"build_problem(unit_copy({json_clean({**spec, 'units': None})!r}, {label!r}, {m!r}, {s!r}))"
    opts = options_for(method, case)
    args = "".join(f", {k}={v!r}" for k, v in opts.items())
    return ("from benchmarks.fuzz_wide_cases import build_problem, unit_copy; import optnav; "
            f"optnav.solve({src}, method={method!r}{args})")


def signature(rec: dict[str, Any], case: dict[str, Any]) -> tuple[str, ...]:
    """What groups defects: category, method, the error's first words, d0 == D1, h tiny."""
    f = case["fields"]
    words = " ".join(str(rec.get("detail", "")).split()[:4])
    return (str(category(rec["outcome"])), rec["stage"].split(":")[0].split("@")[0], words,
            "d0=D1" if f["d0"] == f["D1"] else "", "h<1e-6" if f["h"] < 1e-6 else "")


def findings(paths: list[Path], *, per_signature: int = 1, minimise_cases: bool = True,
             limit: int = 12) -> list[dict[str, Any]]:
    """Distinct defects of the journals, each with a (minimised) one-line reproducer."""
    seen: dict[tuple[str, ...], dict[str, Any]] = {}
    counts: dict[tuple[str, ...], int] = {}
    for path in paths:
        for index, entry in read_journal(path).items():
            case = entry.get("case")
            for rec in entry["records"]:
                name = category(rec["outcome"])
                if name is None or name in IGNORED or case is None:
                    continue
                sig = signature(rec, case)
                counts[sig] = counts.get(sig, 0) + 1
                if sig not in seen:
                    seen[sig] = {"journal": path.name, "case_index": index, "rec": rec, "case": case}
    out = []
    for sig, item in sorted(seen.items(), key=lambda kv: -counts[kv[0]])[:limit]:
        rec, case = item["rec"], item["case"]
        method, label = _stage_parts(rec["stage"])
        small = case
        if minimise_cases and method in optnav.METHODS and not sig[0].startswith("hangs"):
            small = minimise(case, rec["stage"], sig[0])
        out.append({"category": sig[0], "stage": rec["stage"], "count": counts[sig],
                    "journal": item["journal"], "case_index": item["case_index"],
                    "python": one_line(small, method, label) if method in optnav.METHODS else "",
                    "observed": f"{rec['outcome']}: {rec.get('detail', '')}"[:400],
                    "expected": EXPECTED.get(sig[0], "no defect")})
    return out


def write_markdown(items: list[dict[str, Any]], path: Path, header: str) -> None:
    lines = [header, ""]
    for i, it in enumerate(items, 1):
        lines += [f"### {i}. {it['category']} ({it['stage']}, {it['count']} in the journal; "
                  f"{it['journal']} case {it['case_index']})", "```python", it["python"], "```",
                  f"- observed: {it['observed']}", f"- expected: {it['expected']}", ""]
    Path(path).write_text("\n".join(lines), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("journals", nargs="+", type=Path)
    parser.add_argument("--md", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--header", default="# Wide fuzz findings")
    parser.add_argument("--no-minimise", action="store_true")
    parser.add_argument("--limit", type=int, default=12)
    args = parser.parse_args(argv)
    items = findings(args.journals, minimise_cases=not args.no_minimise, limit=args.limit)
    if args.md:
        write_markdown(items, args.md, args.header)
    if args.json:
        from optnav.io import atomic_write

        with atomic_write(args.json, "w") as fh:
            json.dump({"note": args.header, "reproducers": items}, fh, indent=1)
    for it in items:
        print(it["category"], it["stage"], it["count"], it["python"][:200])
    return 0


if __name__ == "__main__":
    sys.exit(main())
