"""A real Zenoh client of the CalTag service: eclipse-zenoh publishes radar frames as .npy and
LiDAR scans as sensor_msgs/msg/PointCloud2 serialised by rosbags (a ROS 2 CDR serializer),
then creates, waits, solves and prints the solution JSON on stdout.

Usage: zenoh_client.py ENDPOINT STATION SESSION DATA_DIR
DATA_DIR holds radar_K_F.npy (frames) and lidar_K_F.npy (N x 3 float32 points) for positions
K, and radar.json (the radar config).
"""

import json
import pathlib
import sys
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

endpoint, station, session, data_dir = sys.argv[1:5]
data = pathlib.Path(data_dir)
ts = get_typestore(Stores.ROS2_HUMBLE)
PointCloud2 = ts.types["sensor_msgs/msg/PointCloud2"]
PointField = ts.types["sensor_msgs/msg/PointField"]
Header = ts.types["std_msgs/msg/Header"]
Time = ts.types["builtin_interfaces/msg/Time"]


def pointcloud2(points: np.ndarray, stamp: float) -> bytes:
    # x, y, z float32 and 4 bytes of padding per point, as many drivers lay it out.
    n = points.shape[0]
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("pad", "<u4")])
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    msg = PointCloud2(
        header=Header(stamp=Time(sec=int(stamp), nanosec=int((stamp % 1) * 1e9)), frame_id="lidar"),
        height=1,
        width=n,
        fields=[
            PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
            for i, name in enumerate("xyz")
        ],
        is_bigendian=False,
        point_step=16,
        row_step=16 * n,
        data=np.frombuffer(rec.tobytes(), dtype=np.uint8),
        is_dense=True,
    )
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))


conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("listen/endpoints", "[]")
prefix = f"caltag/{station}/{session}"


def query(s, key, payload=None):
    for reply in s.get(key, payload=payload, timeout=60.0):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes()
        raise SystemExit(f"query {key} failed: {reply.err.payload.to_bytes().decode()}")
    raise SystemExit(f"query {key}: no reply")


with zenoh.open(conf) as s:
    for _ in range(100):
        if list(s.info.peers_zid()):
            break
        time.sleep(0.05)
    radar = json.loads((data / "radar.json").read_text())
    # The frames and the radar's mounting height as a station would name them.
    export = {"parent_frame": "roof_lidar", "child_frame": "bumper_radar", "child_z_m": -1.35}
    query(s, f"{prefix}/create", json.dumps({"radar": radar, "export": export}).encode())
    answers = []
    s.declare_subscriber(f"{prefix}/detection/*", lambda sample: answers.append(sample))
    errors = []
    s.declare_subscriber(f"{prefix}/error", lambda sample: errors.append(sample.payload.to_bytes()))
    radar_pub = s.declare_publisher(f"{prefix}/radar", congestion_control=zenoh.CongestionControl.BLOCK)
    lidar_pub = s.declare_publisher(f"{prefix}/lidar", congestion_control=zenoh.CongestionControl.BLOCK)
    sent = 0
    for f in sorted(data.glob("radar_*.npy")) + sorted(data.glob("lidar_*.npy")):
        kind, k, n = f.stem.split("_")
        attachment = json.dumps({"position": int(k), "idempotency_key": f.stem}).encode()
        if kind == "radar":
            radar_pub.put(f.read_bytes(), attachment=attachment)
        else:
            points = np.load(f)
            lidar_pub.put(pointcloud2(points, float(n)), attachment=attachment)
        sent += 1
        # One frame in flight at a time: the service's queue never has to drop one.
        deadline = time.time() + 60
        while len(answers) + len(errors) < sent and time.time() < deadline:
            time.sleep(0.005)
    if errors:
        raise SystemExit(f"refused: {errors}")
    print(query(s, f"{prefix}/solve", b'{"method": "kabsch"}').decode())
