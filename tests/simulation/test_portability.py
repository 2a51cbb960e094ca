"""The walks are the same on every x86-64 CPU: numpy's choice of SIMD kernels does not reach them.

numpy takes its AVX-512 kernels where the CPU has them; ``NPY_DISABLE_CPU_FEATURES`` makes it take
the AVX2 ones, as on a CPU without AVX-512. A dataset generated both ways must be the same, bit for
bit. Walk 2 of seed 0 is one that used to diverge within its 60 s (numpy's AVX-512 tan rounds some
slopes differently), so the check covers a case that failed.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from walkbench.simulation.dataset import generate, load_manifest, make_config
from walkbench.simulation.terrain import Terrain, per_segment


def _numpy_avx512_targets():
    from walkbench.harness.numerics import numpy_avx512_targets

    return numpy_avx512_targets()


def _avx512_in_use() -> bool:
    from walkbench.harness import numerics

    features, _ = numerics._numpy_cpu_tables()
    return any(features.get(name) for name in _numpy_avx512_targets())


needs_avx512 = pytest.mark.skipif(
    not _avx512_in_use(), reason="numpy runs no AVX-512 kernels here: both ways are the same kernels"
)


def test_the_walk_s_terrain_never_calls_numpy_s_trigonometry(monkeypatch):
    """numpy picks its trig kernels by CPU; the terrain and the contact kernel's ground rows must not
    use them (on a CPU without AVX-512 that would go unseen by the dataset test below)."""
    import math

    from walkbench.simulation.config import TerrainConfig
    from walkbench.simulation.contact import ground_rows

    def refuse(*args, **kwargs):
        raise AssertionError("numpy's CPU-dependent trigonometry was called")

    for name in ("tan", "cos", "sin", "arctan", "arctan2"):
        monkeypatch.setattr(np, name, refuse)
    terrain = Terrain.generate(TerrainConfig(slope_max=8.0), 200.0, np.random.default_rng(0))
    rows = ground_rows(terrain)
    assert terrain.height(np.linspace(-5.0, 190.0, 50)).shape == (50,)
    assert rows[5].tolist() == [math.tan(s) for s in terrain.slope.tolist()]
    assert per_segment(math.tan, terrain.slope).tolist() == rows[5].tolist()


@needs_avx512
def test_a_dataset_is_the_same_with_numpy_s_avx512_kernels_switched_off(tmp_path):
    config = make_config("quick", episodes=3, seconds=60.0, seed=0)
    native = load_manifest(generate(config, tmp_path / "native", jobs=1))
    code = (
        "import json, sys; from simulation.dataset import generate, load_manifest, make_config; "
        "config = make_config('quick', episodes=3, seconds=60.0, seed=0); "
        "print(json.dumps(load_manifest(generate(config, sys.argv[1], jobs=1))['hash']))"
    )
    env = {**__import__("os").environ, "NPY_DISABLE_CPU_FEATURES": " ".join(_numpy_avx512_targets())}
    result = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "avx2")], env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1]) == native["hash"]
