"""Measure the walker and the dataset pipeline against their targets (given with each measurement).

    python benchmarks/perf/simulation_bench.py [--walks 100] [--beyond 20] [--paper] [--out FILE]

- Gait robustness: ``--walks`` walks of 60 s on the default terrain (slopes +-5 deg, kp 1000-3000):
  fall rate (target <= 1 %) and every walk's mean forward speed (target >= 0.8 m/s).
- Beyond the training ranges: ``--beyond`` walks each on slopes +-8 deg and on kp 500-3000
  (target: fall rate <= 5 %).
- Real-time factor of the complete loop (controller, contact, sensors, logging) in one process:
  5 walks of 60 s, min and median (target >= 25).
- Loop overhead: the episode loop's time a physics step beside a loop that makes only the pybullet
  calls it cannot avoid (getJointStates, two applyExternalForce, setJointMotorControlArray,
  stepSimulation) with the same arguments on the same biped for the same steps, in one process,
  and their ratio, min and median over the repeats (target <= 1.25).
- Parallel speed-up: the same 16 walks of 60 s with ``--jobs 1`` and ``--jobs 2``, worker start-up
  included (target >= 1.8x).
- ``--paper``: time to generate the paper dataset with ``--jobs 2`` (target <= 10 min); it lands in
  the cache, where ``bench run`` will find it.

All walks go through ``walkbench.simulation.dataset.generate``, the same code as ``bench data generate``.
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from walkbench.simulation import jsonio
from walkbench.simulation.biped import ACTUATED


def _walks(profile_kwargs: dict, jobs: int, out: Path):
    from walkbench.simulation.dataset import generate, load_manifest, make_config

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
    from walkbench.simulation.config import SimConfig
    from walkbench.simulation.terrain import Terrain
    from walkbench.simulation.walking import simulate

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


class _Recorder:
    """pybullet with the loop's unavoidable calls recorded: what a bare loop then replays."""

    def __init__(self, pybullet):
        self._p = pybullet
        self.calls: list[tuple] = []

    def __getattr__(self, name):
        return getattr(self._p, name)

    def applyExternalForce(self, *args, **kwargs):  # noqa: N802 - pybullet's name
        self.calls.append(("force", args, kwargs))
        return self._p.applyExternalForce(*args, **kwargs)

    def setJointMotorControlArray(self, *args, **kwargs):  # noqa: N802
        self.calls.append(("torques", args, kwargs))
        return self._p.setJointMotorControlArray(*args, **kwargs)

    def stepSimulation(self, *args, **kwargs):  # noqa: N802
        self.calls.append(("step", args, kwargs))
        return self._p.stepSimulation(*args, **kwargs)

    def getLinkStates(self, *args, **kwargs):  # noqa: N802
        self.calls.append(("links", args, kwargs))
        return self._p.getLinkStates(*args, **kwargs)


def _start(config, terrain):
    """A biped in the pose ``simulate`` starts a walk from, and the pieces it builds."""
    from walkbench.simulation import walking

    body = config.body
    biped = walking.Biped(body)
    q, qd = walking.initial_pose(config)
    q[1] = float(terrain.height(0.0)) - walking._sole_offset(q, body) + 0.001
    biped.reset(q, qd)
    return biped


def _clock() -> tuple[float, float]:
    """Wall-clock and this thread's CPU seconds: on a busy machine the CPU time is the steadier one."""
    return time.perf_counter(), time.thread_time()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    now = _clock()
    return now[0] - start[0], now[1] - start[1]


def _bare_loop(config, terrain, steps: list[list]) -> tuple[float, float]:
    """Seconds (wall, CPU) for the recorded pybullet calls alone, replayed step by step on a fresh biped.

    Called as the episode loop calls them (the same positional and keyword arguments), so that
    the difference between the two loops is the episode loop's own Python and compiled maths. The
    sample's getLinkStates is replayed too, after the step it followed: its forward kinematics
    refreshes the link transforms that applyExternalForce reads, so without it the replayed walk
    would be another walk (it falls), with other costs.
    """
    biped = _start(config, terrain)
    try:
        p, bid, cid, joint_ids = biped.p, biped.id, biped.client, biped.joint_ids
        get_states, set_torques, step_sim = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
        apply_force = p.applyExternalForce
        actuated, torque_mode, world = list(ACTUATED), p.TORQUE_CONTROL, p.WORLD_FRAME
        states = get_states(bid, joint_ids, physicsClientId=cid)
        start = _clock()
        get_links, links = p.getLinkStates, biped.body_links
        for forces, taus, sample in steps:
            for link, force, point in forces:
                apply_force(bid, link, force, point, world, physicsClientId=cid)
            set_torques(bid, actuated, torque_mode, forces=taus, physicsClientId=cid)
            step_sim(physicsClientId=cid)
            states = get_states(bid, joint_ids, physicsClientId=cid)
            if sample:
                get_links(bid, links, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=cid)
        seconds = _since(start)
        del states
        return seconds
    finally:
        biped.close()


def _steps(calls: list[tuple]) -> list[list]:
    """The recorded calls a physics step: [[(link, force, point) ...], torques, sampled after it]."""
    steps: list[list] = []
    forces: list[tuple] = []
    taus = None
    for kind, args, kwargs in calls:
        if kind == "force":
            forces.append((args[1], args[2], args[3]))
        elif kind == "torques":
            taus = kwargs["forces"]
        elif kind == "step":
            steps.append([forces, taus, False])
            forces, taus = [], None
        elif steps:  # links: the sample read after the last step
            steps[-1][2] = True
    return steps


def loop_overhead(repeats: int = 5, seconds: float = 20.0) -> dict:
    """The episode loop's microseconds a physics step beside the bare pybullet calls', and their ratio.

    Each repeat times one walk of the loop, then the replay of its pybullet calls; the ratio is taken
    a repeat (the pair ran close together) and over the minima. Both the wall clock and the thread's
    CPU time are given: the target is on the wall clock, on a quiet machine.
    """
    from walkbench.simulation import walking
    from walkbench.simulation.config import SimConfig
    from walkbench.simulation.terrain import Terrain

    config = SimConfig()
    terrain = Terrain.generate(config.terrain, 3 * seconds + 20, np.random.default_rng([7, 0]))
    walking.simulate(config, Terrain.flat(), 1.0)  # compile / load the kernels first
    recorder: dict = {}
    original_biped, original_run = walking.Biped, walking._run

    class RecordingBiped(walking.Biped):
        def __init__(self, body):
            super().__init__(body)
            self.p = recorder["p"] = _Recorder(self.p)

    setattr(walking, "Biped", RecordingBiped)  # noqa: B010 - a module's class, swapped for one walk
    try:
        walk = walking.simulate(config, terrain, seconds)
    finally:
        setattr(walking, "Biped", original_biped)  # noqa: B010
    steps = _steps(recorder.pop("p").calls)
    n_steps = len(steps)
    # The recorded steps are many small objects: keep the garbage collector from walking them
    # during either loop (it would slow whichever loop allocates more, for no reason of its own).
    gc.collect()
    gc.freeze()
    if n_steps != int(round(walk.sim_seconds / config.body.dt)):
        raise RuntimeError(f"recorded {n_steps} steps, the walk ran {walk.sim_seconds} s")
    timing: dict = {}

    def timed_run(*args, **kwargs):
        start = _clock()
        result = original_run(*args, **kwargs)
        timing["loop"] = _since(start)
        return result

    full: dict[str, list[float]] = {"wall": [], "cpu": []}
    bare: dict[str, list[float]] = {"wall": [], "cpu": []}
    for _ in range(repeats):
        walking._run = timed_run
        try:
            again = walking.simulate(config, terrain, seconds)
        finally:
            walking._run = original_run
        if again.sim_seconds != walk.sim_seconds:
            raise RuntimeError("the timed walk differs from the recorded one")
        replay = _bare_loop(config, terrain, steps)
        for k, clock in enumerate(("wall", "cpu")):
            full[clock].append(timing["loop"][k] / n_steps * 1e6)
            bare[clock].append(replay[k] / n_steps * 1e6)
    gc.unfreeze()
    result: dict = {"repeats": repeats, "steps": n_steps}
    for clock in ("wall", "cpu"):
        loop, calls = full[clock], bare[clock]
        ratios = [f / b for f, b in zip(loop, calls)]
        result[clock] = {
            "loop_us_min": round(min(loop), 2),
            "loop_us_median": round(statistics.median(loop), 2),
            "pybullet_us_min": round(min(calls), 2),
            "pybullet_us_median": round(statistics.median(calls), 2),
            "ratio_of_mins": round(min(loop) / min(calls), 3),
            "ratio_min": round(min(ratios), 3),
            "ratio_median": round(statistics.median(ratios), 3),
        }
    return result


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
    from walkbench.simulation.dataset import generate, load_manifest, make_config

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
    parser.add_argument("--only", choices=("rtf", "overhead", "parallel", "robustness"), help="run one measurement")
    parser.add_argument("--repeats", type=int, default=5, help="repeats of the loop-overhead measurement")
    parser.add_argument("--out", help="also write the results as JSON here")
    args = parser.parse_args(argv)
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="walkbench-simbench-") as scratch:
        tmp = Path(scratch)
        if args.only in (None, "rtf"):
            results["rtf"] = real_time_factor()
            print("real-time factor", json.dumps(results["rtf"]), flush=True)
        if args.only in (None, "overhead"):
            results["overhead"] = loop_overhead(args.repeats)
            print("loop overhead", json.dumps(results["overhead"]), flush=True)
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
