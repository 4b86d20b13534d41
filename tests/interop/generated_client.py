"""A whole calibration through a client generated from api/openapi.yaml by openapi-python-client
(pinned in .ci/requirements.txt): the client is generated now, into OUT, and used as a
station's software would use it — create a session, upload radar frames and LiDAR scans at
each place, list the detections, solve, fetch the URDF.

Usage: generated_client.py BASE_URL TOKEN SPEC OUT DATA_DIR
DATA_DIR: radar.json, radar_K.npy and lidar_K_F.pcd (scans F of a dwell) for places K = 0, 1, ...
Prints one JSON line: the solution and what the client parsed.
"""

import json
import pathlib
import subprocess
import sys

import numpy as np

base, token, spec, out, data_dir = sys.argv[1:6]
out, data = pathlib.Path(out), pathlib.Path(data_dir)
out.mkdir(parents=True, exist_ok=True)
# The generator reads text/* and JSON bodies; the exports' registered types (application/yaml,
# application/xml) are mapped to text with its own content_type_overrides, as README shows.
(out / "config.yaml").write_text(
    "post_hooks: []\n"
    "package_name_override: caltag_client\n"
    "content_type_overrides:\n"
    "  application/yaml: text/plain\n"
    "  application/xml: text/plain\n"
)
gen = subprocess.run(
    [
        str(pathlib.Path(sys.executable).parent / "openapi-python-client"),
        "generate",
        "--path",
        spec,
        "--config",
        str(out / "config.yaml"),
        "--output-path",
        str(out / "client"),
        "--overwrite",
    ],
    capture_output=True,
    text=True,
)
if gen.returncode != 0:
    raise SystemExit(f"generation failed:\n{gen.stdout}\n{gen.stderr}")
# A schema or response the generator could not read is left out with a warning: a defect here.
# (It also notes media types it has no body type for, such as application/x-npy, and uses the
# operation's application/octet-stream instead; those notes are fine.)
left_out = [w for w in ["Unable to parse", "Could not find", "removal of", "will be omitted"] if w in gen.stdout]
if left_out:
    raise SystemExit(f"the generator left parts out ({left_out}):\n{gen.stdout}")
sys.path.insert(0, str(out / "client"))

from caltag_client import AuthenticatedClient  # noqa: E402
from caltag_client.api.sessions import create_session  # noqa: E402
from caltag_client.api.solve import get_urdf, solve  # noqa: E402
from caltag_client.api.uploads import list_detections, upload_lidar, upload_radar  # noqa: E402
from caltag_client.models import (  # noqa: E402
    CreateSession,
    DetectionRecord,
    ErrorBody,
    LidarFound,
    SolutionView,
    SolveOverrides,
    TagFound,
)
from caltag_client.types import File  # noqa: E402

client = AuthenticatedClient(base_url=base, token=token, timeout=120.0)
radar = json.loads((data / "radar.json").read_text())
created = create_session.sync(
    client=client, body=CreateSession.from_dict({"station": "eol-gen", "radar": radar})
)
assert not isinstance(created, ErrorBody) and created is not None, created
sid = created.id
places = sorted(int(p.stem.split("_")[1]) for p in data.glob("radar_*.npy"))
for k in places:
    # The generated radar upload sends application/octet-stream: raw int16 samples in the
    # session's shape, as a radar's driver hands them over.
    raw = np.load(data / f"radar_{k}.npy").astype("<i2").tobytes()
    r = upload_radar.sync(id=sid, client=client, body=File(payload=raw), position=k)
    assert isinstance(r, DetectionRecord), f"radar {k}: {r}"
    # A dwell of scans at each place; the session merges them, so a first scan alone may
    # not show the board yet (answered as a typed fiducial_not_found).
    found = False
    for f in sorted(data.glob(f"lidar_{k}_*.pcd")):
        r = upload_lidar.sync(id=sid, client=client, body=File(payload=f.read_bytes()), position=k)
        if isinstance(r, ErrorBody):
            assert r.error.code == "fiducial_not_found", f"{f.name}: {r}"
        else:
            assert isinstance(r, DetectionRecord), f"{f.name}: {r}"
            found = found or isinstance(r.detail, LidarFound)
    assert found, f"place {k}: no LiDAR detection found the board"
detections = list_detections.sync(id=sid, client=client)
assert isinstance(detections, list), detections
kinds = sorted({type(d.detail).__name__ for d in detections})
# Every detail parsed into one of the outcome models (found, or a not-found reason).
assert all(k.startswith(("Tag", "Lidar")) for k in kinds), kinds
assert sum(isinstance(d.detail, TagFound) for d in detections) == len(places), kinds
sol = solve.sync(id=sid, client=client, body=SolveOverrides())
assert isinstance(sol, SolutionView), sol
urdf = get_urdf.sync(id=sid, client=client)
assert isinstance(urdf, str) and "<robot" in urdf, urdf
print(
    json.dumps(
        {
            "x_m": sol.x_m,
            "y_m": sol.y_m,
            "yaw_rad": sol.yaw_rad,
            "positions": list(sol.positions),
            "detections": len(detections),
            "detail_types": kinds,
        }
    )
)
