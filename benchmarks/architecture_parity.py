"""Before/after parity of the one-house redesign (issue 19): every example and benchmark, then and now.

Each script runs with ``--quick`` twice on this machine: at a base commit (default ``153224a``,
the last commit before the redesign; ``git archive <commit>`` unpacked into a temporary folder and
run from there with ``PYTHONPATH=<folder>/src``) and at the working tree (``PYTHONPATH=src``),
with this interpreter, one run at a time, base and current alternating in order from script to
script so that both share the machine's noise. Both runs get the same environment: one BLAS
thread (:func:`plantwise.scripting.single_threaded_blas`, inherited) and ``PLANTWISE_DATA`` set
to the shared data folder. A base script that had no ``--output`` yet writes into its temporary
tree. Nothing is cached: every invocation runs every chosen script at both commits.

The last line of each run (its headline JSON) is flattened to leaves (``a.b`` for nested objects,
``a[0]`` for list items). A leaf is a performance figure when a component of its path contains
``time``, ``second``, ``speed``, ``wall``, ``rss``, ``peak``, ``_mb``, ``mib``, ``gflops`` or
``load_average``, ends in ``_s`` or contains ``_s_``, or is one of ``ratio`` (gram_pass: time
over the BLAS floor), ``ratio_to_blas_floor``, ``memory_ratio``, ``cpus``, ``targets_met`` (time
and memory targets), or the outcomes of a time budget ``n_max``, ``n_common``, ``best_peer`` and
``largest_interconnect_size``. Performance figures are reported with their change in percent and
do not count towards parity. Every other numeric leaf is a headline value, reported before, after
and as the relative change ``|after - before| / |before|`` (0 when both are equal, infinite when
only the base is 0); every other leaf (string, boolean, null) and every leaf present at one
commit only is a mismatch.

Also measured on the working tree: ``estimators_registered`` (``len(plantwise.identify.ESTIMATORS)``),
``conformance_failures`` (failed and erroring tests of ``pytest tests/identify/test_conformance.py``
in a subprocess; null when that file does not exist) and ``upward_imports`` (the import chains
that break the layer contract of ``pyproject.toml``, as reported by import-linter's
``lint-imports``).

``--quick`` compares eight short scripts (``QUICK_SCRIPTS``: the combine, cascade, grey-box,
Gram and detection paths; 55 s of runs per commit on a quiet 2-core machine, measured at the
base, so about 2 minutes in all); the full run compares all 22 (about 15 minutes per commit).
``--scripts`` picks scripts by path or name.

Writes ``<output>/architecture_parity.json`` (``architecture_parity_quick.json`` with ``--quick``;
default ``benchmarks/results``) with both runs of every script and the comparison.

Last line printed: one JSON object with ``scripts_compared`` (scripts that ran at both commits),
``max_rel_change_headline`` (largest relative change of a headline value over those scripts),
``headline_mismatches`` (non-numeric or one-sided leaves), ``failed_scripts`` (script and commit
of every failed run), ``estimators_registered``, ``conformance_failures`` and ``upward_imports``.

Usage::

    python benchmarks/architecture_parity.py --quick
    python benchmarks/architecture_parity.py [--base COMMIT] [--scripts NAME ...] [--output DIR]
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from plantwise.data.daisy import default_data_root
from plantwise.errors import MissingDependencyError, PlantwiseError
from plantwise.identify import ESTIMATORS
from plantwise.scripting import ScriptParser, print_headline

ROOT = Path(__file__).resolve().parents[1]
BASE_COMMIT = "153224a"
QUICK_SCRIPTS = ("examples/merge_oracle.py", "examples/merge_three_models.py",
                 "examples/interconnected_uncertainty.py", "examples/double_tank.py", "benchmarks/gram_pass.py",
                 "benchmarks/greybox.py", "benchmarks/propagate.py", "benchmarks/detect.py")
RUN_TIMEOUT_S = 1800.0
PERFORMANCE_MARKERS = ("time", "second", "speed", "wall", "rss", "peak", "_mb", "mib", "gflops", "load_average")
PERFORMANCE_NAMES = {"ratio", "ratio_to_blas_floor", "memory_ratio", "cpus", "targets_met",
                     "n_max", "n_common", "best_peer", "largest_interconnect_size"}
CONFORMANCE = Path("tests/identify/test_conformance.py")


def all_scripts() -> list[str]:
    """Every example and benchmark of the working tree but this one, as paths relative to the repository."""
    found = sorted((ROOT / "examples").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
    return [str(p.relative_to(ROOT)) for p in found if p.name != Path(__file__).name]


def choose(names: list[str] | None, quick: bool) -> list[str]:
    """The scripts to compare: ``names`` (paths or stems), else the quick subset or all."""
    scripts = all_scripts()
    if not names:
        return list(QUICK_SCRIPTS) if quick else scripts
    chosen = []
    for name in names:
        hits = [s for s in scripts if name in (s, Path(s).stem, Path(s).name)]
        if len(hits) != 1:
            raise PlantwiseError(f"--scripts {name!r} matches {len(hits)} scripts; name one of {scripts}")
        chosen.append(hits[0])
    return chosen


def materialize(commit: str, folder: Path) -> str:
    """Unpack ``commit`` of this repository into ``folder``; return its full hash."""
    sha = subprocess.run(["git", "rev-parse", "--verify", f"{commit}^{{commit}}"], cwd=ROOT, capture_output=True,
                         text=True)
    if sha.returncode != 0:
        raise PlantwiseError(f"base commit {commit!r} is not in {ROOT}: {sha.stderr.strip()}; pass --base COMMIT")
    archive = subprocess.Popen(["git", "archive", sha.stdout.strip()], cwd=ROOT, stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(folder)], stdin=archive.stdout, check=True)
    archive.stdout.close()
    if archive.wait() != 0:
        raise PlantwiseError(f"git archive {commit} failed")
    return sha.stdout.strip()


def run_script(tree: Path, script: str, output: Path) -> dict[str, Any]:
    """One ``--quick`` run of ``tree/script``; its wall time, return code and last line."""
    source = tree / script
    if not source.is_file():
        return {"status": "missing"}
    command = [sys.executable, script, "--quick"]
    text = source.read_text()
    if '"--output"' in text or "ScriptParser(" in text:
        command += ["--output", str(output)]
    env = {**os.environ, "PYTHONPATH": str(tree / "src"),
           "PLANTWISE_DATA": os.environ.get("PLANTWISE_DATA", str(default_data_root()))}
    start = time.perf_counter()
    try:
        done = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return {"status": "failed", "reason": f"timeout after {RUN_TIMEOUT_S:.0f} s", "wall_s": RUN_TIMEOUT_S}
    wall = time.perf_counter() - start
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    record = {"wall_s": wall, "returncode": done.returncode, "command": " ".join(command)}
    if done.returncode != 0:
        return {**record, "status": "failed", "reason": done.stderr.strip().splitlines()[-1:] or ["no stderr"]}
    try:
        headline = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        return {**record, "status": "failed", "reason": "the last line is not JSON"}
    return {**record, "status": "ok", "headline": headline}


def flatten(value: Any, path: str = "") -> dict[str, Any]:
    """Leaves of a JSON value by path (``a.b``, ``a[0]``)."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in flatten(item, f"{path}.{key}" if path else key).items()}
    if isinstance(value, list):
        return {k: v for i, item in enumerate(value) for k, v in flatten(item, f"{path}[{i}]").items()}
    return {path: value}


def is_performance(path: str) -> bool:
    """Whether a leaf is a time, speed, memory or machine figure (see the module docstring)."""
    parts = [p.lower() for p in re.split(r"[.\[\]]", path) if p and not p.isdigit()]
    return any(p in PERFORMANCE_NAMES or p.endswith("_s") or "_s_" in p or any(m in p for m in PERFORMANCE_MARKERS)
               for p in parts)


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def relative_change(before: float, after: float) -> float:
    if before == after or (math.isnan(before) and math.isnan(after)):
        return 0.0
    if before == 0 or math.isnan(before) or math.isnan(after):
        return math.inf
    return abs(after - before) / abs(before)


def compare(before: dict[str, Any], after: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """Headline values, performance figures and mismatches of two headlines."""
    old, new = flatten(before), flatten(after)
    rows: dict[str, list[dict[str, Any]]] = {"headline": [], "performance": [], "mismatches": []}
    for key in sorted(set(old) | set(new)):
        if key not in old or key not in new:
            rows["mismatches"].append({"key": key, "before": old.get(key), "after": new.get(key),
                                       "why": "only at " + ("the base" if key in old else "the working tree")})
            continue
        a, b = old[key], new[key]
        if is_performance(key):
            change = 100.0 * (b - a) / a if is_number(a) and is_number(b) and a else None
            rows["performance"].append({"key": key, "before": a, "after": b, "change_percent": change})
        elif is_number(a) and is_number(b):
            rows["headline"].append({"key": key, "before": a, "after": b, "rel_change": relative_change(a, b)})
        elif a != b:
            rows["mismatches"].append({"key": key, "before": a, "after": b, "why": "differs"})
    return rows


def conformance_failures() -> int | None:
    """Failed plus erroring tests of the estimator conformance suite (None if it does not exist)."""
    if not (ROOT / CONFORMANCE).is_file():
        return None
    done = subprocess.run([sys.executable, "-m", "pytest", str(CONFORMANCE), "-q", "-p", "no:cacheprovider"],
                          cwd=ROOT, capture_output=True, text=True)
    tail = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
    counts = {word: int(n) for n, word in re.findall(r"(\d+) (failed|errors?)\b", tail)}
    if done.returncode not in (0, 1) or (done.returncode == 1 and not counts):
        raise PlantwiseError(f"pytest {CONFORMANCE} did not run (exit {done.returncode}): {tail or done.stderr[-500:]}")
    return sum(counts.values())


def upward_imports() -> int:
    """Import chains that break the layer contract, as ``lint-imports`` lists them."""
    lint = Path(sys.executable).with_name("lint-imports")
    if not lint.is_file():
        raise MissingDependencyError("lint-imports (import-linter) is not installed; run pip install -e '.[test]'")
    done = subprocess.run([str(lint), "--config", str(ROOT / "pyproject.toml"), "--no-cache"], cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT / "src")}, capture_output=True, text=True)
    if done.returncode not in (0, 1) or "Contracts:" not in done.stdout:
        raise PlantwiseError(f"lint-imports did not run (exit {done.returncode}): {done.stderr[-500:]}")
    return sum(1 for line in done.stdout.splitlines() if re.match(r"- plantwise\S* -> plantwise", line))


def show(fmt_value: Any) -> str:
    return f"{fmt_value:.6g}" if is_number(fmt_value) else json.dumps(fmt_value)


def print_comparison(script: str, runs: dict[str, dict[str, Any]],
                     rows: dict[str, list[dict[str, Any]]] | None) -> None:
    base, current = runs["base"], runs["current"]
    walls = "  ".join(f"{k} {r['wall_s']:.1f} s" for k, r in runs.items() if "wall_s" in r)
    print(f"\n== {script}   ({walls})")
    if rows is None:
        for label, r in (("base", base), ("current", current)):
            if r["status"] != "ok":
                print(f"   {label}: {r['status']} {r.get('reason', '')}")
        return
    if rows["headline"]:
        print(f"   {'headline value':<52}{'before':>14}{'after':>14}{'rel. change':>13}")
    for row in rows["headline"]:
        print(f"   {row['key'][:51]:<52}{show(row['before']):>14}{show(row['after']):>14}{row['rel_change']:>13.2e}")
    for row in rows["mismatches"]:
        print(f"   MISMATCH {row['key']}: {show(row['before'])} -> {show(row['after'])} ({row['why']})")
    if rows["performance"]:
        print(f"   {'performance (not compared)':<52}{'before':>14}{'after':>14}{'change %':>13}")
    for row in rows["performance"]:
        change = "" if row["change_percent"] is None else f"{row['change_percent']:+.1f}"
        print(f"   {row['key'][:51]:<52}{show(row['before']):>14}{show(row['after']):>14}{change:>13}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = ScriptParser(__doc__, __file__, quick=f"{len(QUICK_SCRIPTS)} short scripts instead of all")
    parser.add_argument("--base", default=BASE_COMMIT, help=f"the commit before the redesign (default {BASE_COMMIT})")
    parser.add_argument("--scripts", nargs="+", metavar="NAME", help="scripts to compare (path or name)")
    args = parser.parse_args(argv)
    scripts = choose(args.scripts, args.quick)
    started = time.perf_counter()
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="plantwise-parity-") as tmp:
        trees = {"base": Path(tmp) / "base", "current": ROOT}
        trees["base"].mkdir()
        base_sha = materialize(args.base, trees["base"])
        print(f"base {args.base} ({base_sha[:12]}) in {trees['base']}; current: the working tree {ROOT}")
        for k, script in enumerate(scripts):
            order = ("base", "current") if k % 2 == 0 else ("current", "base")
            runs = {}
            for label in order:
                runs[label] = run_script(trees[label], script, Path(tmp) / "output" / label / Path(script).stem)
            runs = {label: runs[label] for label in ("base", "current")}
            ok = all(r["status"] == "ok" for r in runs.values())
            rows = compare(runs["base"]["headline"], runs["current"]["headline"]) if ok else None
            print_comparison(script, runs, rows)
            results[script] = {"base": runs["base"], "current": runs["current"], "comparison": rows}
    compared = {s: r["comparison"] for s, r in results.items() if r["comparison"] is not None}
    changes = [row["rel_change"] for rows in compared.values() for row in rows["headline"]]
    summary = {
        "scripts_compared": len(compared),
        "max_rel_change_headline": max(changes, default=0.0),
        "headline_mismatches": sum(len(rows["mismatches"]) for rows in compared.values()),
        "failed_scripts": [f"{s} ({label}: {r[label]['status']})" for s, r in results.items()
                           for label in ("base", "current") if r[label]["status"] != "ok"],
        "estimators_registered": len(ESTIMATORS),
        "conformance_failures": conformance_failures(),
        "upward_imports": upward_imports(),
    }
    record = {"summary": summary, "base_commit": base_sha, "scripts": results,
              "mode": "quick" if args.quick else "full",
              "python": sys.executable, "total_s": time.perf_counter() - started,
              "performance_rule": {"markers": PERFORMANCE_MARKERS, "names": sorted(PERFORMANCE_NAMES),
                                   "suffix": "_s", "infix": "_s_"}}
    path = args.output / ("architecture_parity_quick.json" if args.quick else "architecture_parity.json")
    path.write_text(json.dumps(record, indent=2) + "\n")
    print(f"\nwrote {path} in {record['total_s']:.0f} s")
    return print_headline(summary)


if __name__ == "__main__":
    main()
