"""Run every benchmark, one after the other (never in parallel: they time things).

    python benchmarks/run_all.py [--quick] [--only controller_step,scaling]

Each script runs in its own process, prints its tables and writes
``benchmarks/results/<name>.json``; this script then prints which ones succeeded and how
long each took, and exits non-zero if any failed. ``sim_speed.py`` is included when present.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = (
    "controller_step",
    "compare_controllers",
    "robustness",
    "scaling",
    "asymmetry",
    "push_recovery",
    "gaits",
    "stand_push",
    "footprint_push",
    "leg_drag",
    "sim_speed",
    "sweep_speed",
)


def supports_quick(path: Path) -> bool:
    """True if the script's --help lists --quick."""
    try:
        out = subprocess.run(
            [sys.executable, str(path), "--help"],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return False
    return "--quick" in out.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="quick mode of every script")
    parser.add_argument(
        "--only", default="", help="comma-separated subset of " + ", ".join(SCRIPTS)
    )
    args = parser.parse_args(argv)
    chosen = [s.strip() for s in args.only.split(",") if s.strip()] or list(SCRIPTS)
    unknown = sorted(set(chosen) - set(SCRIPTS))
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; valid: {', '.join(SCRIPTS)}")
    outcomes = []
    for name in chosen:
        path = HERE / f"{name}.py"
        if not path.is_file():
            outcomes.append((name, "absent", 0.0))
            continue
        cmd = [sys.executable, str(path)]
        if args.quick and supports_quick(path):
            cmd.append("--quick")
        print(f"\n=== {name} ({' '.join(cmd[1:])}) ===", flush=True)
        tic = time.perf_counter()
        code = subprocess.run(cmd, check=False).returncode
        outcomes.append(
            (name, "ok" if code == 0 else f"failed (exit {code})", time.perf_counter() - tic)
        )
    print("\n=== summary ===")
    width = max(len(n) for n, _, _ in outcomes)
    for name, status, wall in outcomes:
        print(f"{name.ljust(width)}  {status:18s}  {wall:7.1f} s")
    return 0 if all(s in ("ok", "absent") for _, s, _ in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
