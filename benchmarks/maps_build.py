"""Time the build of 25 terrain setups at 64 x 64 (SPEC 9); prints one line.

Run from the repository root: ``python benchmarks/maps_build.py``. The DEM load (cached after the
first call) is timed separately from the build of the setups.
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing

from ergosense.maps import load_dem, terrain_maps  # noqa: E402

t0 = time.perf_counter()
load_dem()
t1 = time.perf_counter()
maps = terrain_maps(25, grid=64, seed=0)
t2 = time.perf_counter()
print(
    f"terrain_maps: 25 setups x {maps.shape[1]} maps at {maps.shape[2]}x{maps.shape[3]} in "
    f"{t2 - t1:.3f} s ({1e3 * (t2 - t1) / 25:.1f} ms/setup); DEM load {t1 - t0:.3f} s"
)
