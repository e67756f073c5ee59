"""Wall time of a 100-run sweep on one and on two local worker processes, and their ratio.

The sweep: solo12 standing for 0.3 s under the shipped ``hqp_legged``, 100 runs with the CoM
task's gain drawn from U(100, 400) (a seeded random design). Each configuration runs in a
fresh folder, alternated ``--repeats`` times; the figure is the ratio of the two wall times
within one repeat (min and median over the repeats), since the machine is shared.

    python benchmarks/sweep_speed.py [--runs 100] [--repeats 2] [--quick]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc.experiments.sweep import SweepDefinition, run_sweep


def definition(runs: int) -> SweepDefinition:
    return SweepDefinition.from_dict(
        {
            "name": "sweep_speed",
            "scenario": "solo12_stand",
            "design": {"kind": "random", "runs": runs, "seed": 0},
            "parameter": [
                {"path": "controller.tasks.com.kp", "low": 100.0, "high": 400.0},
                {"path": "scenario.sim.duration_s", "values": [0.3]},
            ],
        }
    )


def timed(sweep: SweepDefinition, workers: int) -> dict[str, Any]:
    folder = Path(tempfile.mkdtemp(prefix="sweep-speed-"))
    try:
        result = run_sweep(sweep, folder / "out", workers=workers)
        assert len(result.rows) == sweep.runs and not result.failed, result.failed[:1]
        return {"workers": workers, "wall_s": result.wall_s, "runs": len(result.rows)}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="20 runs, one repeat")
    args = parser.parse_args(argv)
    runs, repeats = (20, 1) if args.quick else (args.runs, args.repeats)
    sweep = definition(runs)
    samples: list[dict[str, Any]] = []
    for _ in range(repeats):
        one, two = timed(sweep, 1), timed(sweep, 2)
        samples.append({"one": one, "two": two, "ratio": two["wall_s"] / one["wall_s"]})
    ratios = [s["ratio"] for s in samples]
    rows = [
        [i, f"{s['one']['wall_s']:.1f}", f"{s['two']['wall_s']:.1f}", f"{s['ratio']:.3f}"]
        for i, s in enumerate(samples)
    ]
    print(
        common.format_table(
            ["repeat", "1 worker (s)", "2 workers (s)", "ratio 2/1"],
            rows,
            title=f"{runs}-run sweep (solo12 standing 0.3 s), local process pool",
        )
    )
    stats = common.stats(ratios)
    print(f"ratio 2 workers / 1 worker: min {stats['min']:.3f}, median {stats['median']:.3f}")
    payload = {"runs": runs, "repeats": repeats, "samples": samples, "ratio": stats}
    print(f"wrote {common.write_result('sweep_speed', payload)}")
    return payload


if __name__ == "__main__":
    main()
