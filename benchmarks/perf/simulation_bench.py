"""Measure the walker and the dataset pipeline against the simulation issue's numbers.

    python benchmarks/perf/simulation_bench.py [--walks 100] [--beyond 20] [--paper] [--out FILE]

- Gait robustness: ``--walks`` walks of 60 s on the default terrain (slopes +-5 deg, kp 1000-3000):
  fall rate (target <= 1 %) and every walk's mean forward speed (target >= 0.8 m/s).
- Beyond the training ranges: ``--beyond`` walks each on slopes +-8 deg and on kp 500-3000
  (target: fall rate <= 5 %).
- Real-time factor of the complete loop (controller, contact, sensors, logging) in one process:
  5 walks of 60 s, min and median (target >= 25).
- Parallel speed-up: the same 16 walks of 60 s with ``--jobs 1`` and ``--jobs 2``, worker start-up
  included (target >= 1.8x).
- ``--paper``: time to generate the paper dataset with ``--jobs 2`` (target <= 10 min); it lands in
  the cache, where ``bench run`` will find it.

All walks go through ``simulation.dataset.generate``, the same code as ``bench data generate``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from simulation import jsonio


def _walks(profile_kwargs: dict, jobs: int, out: Path):
    from simulation.dataset import generate, load_manifest, make_config

    config = make_config("paper", **profile_kwargs)
    start = time.perf_counter()
    folder = generate(config, out, jobs=jobs)
    wall = time.perf_counter() - start
    return load_manifest(folder), wall


def robustness(label: str, n: int, jobs: int, tmp: Path, **terrain) -> dict:
    manifest, wall = _walks({"episodes": n, "seconds": 60.0, "seed": 1000, **terrain}, jobs, tmp / label)
    speeds = [w["mean_speed"] for w in manifest["walks"]]
    falls = manifest["falls"]["count"]
    return {
        "label": label,
        "walks": n,
        "falls": falls,
        "fall_rate": falls / n,
        "min_speed": min(speeds),
        "median_speed": statistics.median(speeds),
        "max_speed": max(speeds),
        "walks_below_0.8": sum(s < 0.8 for s in speeds),
        "wall_s": round(wall, 1),
    }


def real_time_factor(repeats: int = 5, seconds: float = 60.0) -> dict:
    from simulation.config import SimConfig
    from simulation.episode import simulate
    from simulation.terrain import Terrain

    config = SimConfig()
    simulate(config, Terrain.flat(), 1.0)  # compile / load the kernels first
    factors = []
    for k in range(repeats):
        terrain = Terrain.generate(config.terrain, 3 * seconds + 20, np.random.default_rng([7, k]))
        start = time.perf_counter()
        walk = simulate(config, terrain, seconds)
        factors.append(walk.sim_seconds / (time.perf_counter() - start))
    return {
        "repeats": repeats,
        "seconds": seconds,
        "rtf_min": round(min(factors), 2),
        "rtf_median": round(statistics.median(factors), 2),
        "rtf_all": [round(f, 2) for f in factors],
    }


def parallel_speedup(tmp: Path, n: int = 16, seconds: float = 60.0) -> dict:
    _, one = _walks({"episodes": n, "seconds": seconds, "seed": 2000}, 1, tmp / "jobs1")
    _, two = _walks({"episodes": n, "seconds": seconds, "seed": 2000}, 2, tmp / "jobs2")
    return {
        "walks": n,
        "seconds": seconds,
        "wall_jobs1_s": round(one, 2),
        "wall_jobs2_s": round(two, 2),
        "speedup": round(one / two, 3),
    }


def paper_generation(jobs: int = 2) -> dict:
    from simulation.dataset import generate, load_manifest, make_config

    config = make_config("paper")
    start = time.perf_counter()
    folder = generate(config, jobs=jobs, progress=True)
    wall = time.perf_counter() - start
    manifest = load_manifest(folder)
    return {
        "folder": str(folder),
        "wall_s": round(wall, 1),
        "jobs": jobs,
        "splits": {
            s: {"walks": len(v["episodes"]), "samples": v["samples"], "hours": round(v["seconds"] / 3600, 3)}
            for s, v in manifest["splits"].items()
        },
        "falls": manifest["falls"]["count"],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--walks", type=int, default=100)
    parser.add_argument("--beyond", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--paper", action="store_true", help="also time the paper dataset's generation")
    parser.add_argument("--only", choices=("rtf", "parallel", "robustness"), help="run one measurement")
    parser.add_argument("--out", help="also write the results as JSON here")
    args = parser.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory(prefix="walkbench-simbench-") as tmp:
        tmp = Path(tmp)
        if args.only in (None, "rtf"):
            results["rtf"] = real_time_factor()
            print("real-time factor", json.dumps(results["rtf"]), flush=True)
        if args.only in (None, "parallel"):
            results["parallel"] = parallel_speedup(tmp)
            print("parallel", json.dumps(results["parallel"]), flush=True)
        if args.only in (None, "robustness"):
            results["robustness"] = [robustness("default", args.walks, args.jobs, tmp)]
            print("robustness", json.dumps(results["robustness"][-1]), flush=True)
        if args.beyond and args.only in (None, "robustness"):
            results["robustness"].append(robustness("slopes_8deg", args.beyond, args.jobs, tmp, slope_max=8.0))
            print("robustness", json.dumps(results["robustness"][-1]), flush=True)
            results["robustness"].append(
                robustness("kp_500_3000", args.beyond, args.jobs, tmp, stiffness=(500.0, 3000.0))
            )
            print("robustness", json.dumps(results["robustness"][-1]), flush=True)
    if args.paper:
        results["paper"] = paper_generation(args.jobs)
        print("paper dataset", json.dumps(results["paper"]), flush=True)
    if args.out:
        jsonio.write(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
