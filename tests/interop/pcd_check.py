"""PCD files crossed with pypcd4 (its LZF is python-neo-lzf, liblzf in C).

Usage:
  pcd_check.py read DIR   pypcd4 reads DIR/ours_{ascii,binary,binary_compressed}.pcd and
                          compares x y z intensity with DIR/cloud.npy (numpy's own reader).
  pcd_check.py write DIR  pypcd4 writes DIR/theirs_{ascii,binary,binary_compressed}.pcd from a
                          seeded cloud saved as DIR/theirs.npy (float32 N x 4, by numpy).
Prints one JSON line.
"""

import json
import pathlib
import sys

import numpy as np
from pypcd4 import Encoding, PointCloud

mode, folder = sys.argv[1], pathlib.Path(sys.argv[2])
ENCODINGS = {"ascii": Encoding.ASCII, "binary": Encoding.BINARY, "binary_compressed": Encoding.BINARY_COMPRESSED}

if mode == "read":
    want = np.load(folder / "cloud.npy").astype(np.float32)
    report = {}
    for name in ENCODINGS:
        path = folder / f"ours_{name}.pcd"
        pc = PointCloud.from_path(path)
        got = pc.numpy(("x", "y", "z", "intensity")).astype(np.float32)
        assert got.shape == want.shape, (name, got.shape, want.shape)
        # ascii prints each float32 in its shortest round-trip form: exact as well.
        assert np.array_equal(got, want), (name, np.abs(got - want).max())
        report[name] = path.stat().st_size
    print(json.dumps({"read": report}))
elif mode == "write":
    rng = np.random.default_rng(11)
    n = 5000
    # A ring-like scan: ranges 2-30 m, azimuths in order, heights of 16 beams, 8-bit intensity.
    az = np.sort(rng.uniform(-np.pi, np.pi, n))
    r = rng.uniform(2.0, 30.0, n)
    beam = rng.integers(0, 16, n)
    xyz = np.stack([r * np.cos(az), r * np.sin(az), r * np.tan(np.radians(-15 + 2 * beam))], axis=1)
    cloud = np.concatenate([xyz, rng.integers(0, 256, (n, 1))], axis=1).astype(np.float32)
    np.save(folder / "theirs.npy", cloud)
    sizes = {}
    for name, enc in ENCODINGS.items():
        path = folder / f"theirs_{name}.pcd"
        PointCloud.from_xyzi_points(cloud).save(path, encoding=enc)
        sizes[name] = path.stat().st_size
    print(json.dumps({"written": sizes}))
else:
    raise SystemExit(f"unknown mode {mode}")
