"""Writes a rosbag2 recording with rosbags (the pure-Python ROS 2 bag library), as a vehicle's
`ros2 bag record` would: radar cubes as std_msgs/msg/Int16MultiArray (layout.dim labelled
antennas, chirps, samples), or Float32MultiArray for float cubes and for complex ones (a last
dimension `iq` of size 2: I then Q), and LiDAR scans as sensor_msgs/msg/PointCloud2 (x, y, z float32,
4 bytes of padding per point, header stamp = the scan's time).

    python write_bag.py MANIFEST.json OUT_DIR mcap|sqlite3

MANIFEST: {"radar_topic": T, "lidar_topic": T, "messages": [{"kind": "radar"|"lidar",
"t_ns": N, "file": "x.npy"}, ...]} with paths relative to the manifest; radar files int16, float
or complex (antennas, chirps, samples), LiDAR files float (N, 3).
"""

import json
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main() -> None:
    manifest_path, out, storage = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    manifest = json.loads(manifest_path.read_text())
    base = manifest_path.parent
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    I16 = T["std_msgs/msg/Int16MultiArray"]
    F32 = T["std_msgs/msg/Float32MultiArray"]
    Layout = T["std_msgs/msg/MultiArrayLayout"]
    Dim = T["std_msgs/msg/MultiArrayDimension"]
    PointCloud2 = T["sensor_msgs/msg/PointCloud2"]
    PointField = T["sensor_msgs/msg/PointField"]
    Header = T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    with Writer(out, version=8, storage_plugin=plugin) as w:
        radar = None
        lidar = w.add_connection(manifest["lidar_topic"], PointCloud2.__msgtype__, typestore=ts)
        for m in manifest["messages"]:
            a = np.load(base / m["file"])
            t = int(m["t_ns"])
            if m["kind"] == "radar":
                labels = ["antennas", "chirps", "samples"]
                if a.dtype == np.int16:
                    kind, data = I16, np.ascontiguousarray(a, dtype=np.int16)
                elif np.iscomplexobj(a):
                    kind, labels = F32, labels + ["iq"]
                    data = np.ascontiguousarray(a, dtype=np.complex64).view(np.float32)
                    data = data.reshape(a.shape + (2,))
                else:
                    kind, data = F32, np.ascontiguousarray(a, dtype=np.float32)
                if radar is None:
                    radar = w.add_connection(manifest["radar_topic"], kind.__msgtype__,
                                             typestore=ts)
                shape = data.shape
                strides = [int(np.prod(shape[k:])) for k in range(len(shape))]
                dims = [Dim(label=lbl, size=int(n), stride=s)
                        for lbl, n, s in zip(labels, shape, strides)]
                msg = kind(layout=Layout(dim=dims, data_offset=0), data=data.reshape(-1))
                w.write(radar, t, ts.serialize_cdr(msg, kind.__msgtype__))
            else:
                pts = np.ascontiguousarray(a, dtype="<f4")
                step = 16
                data = np.zeros((len(pts), step), dtype=np.uint8)
                data[:, :12] = pts.view(np.uint8).reshape(len(pts), 12)
                fields = [PointField(name=nm, offset=4 * k, datatype=7, count=1)
                          for k, nm in enumerate("xyz")]
                msg = PointCloud2(
                    header=Header(stamp=Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000),
                                  frame_id="lidar"),
                    height=1, width=len(pts), fields=fields, is_bigendian=False,
                    point_step=step, row_step=step * len(pts), data=data.reshape(-1),
                    is_dense=True)
                # The log time trails the stamp, as a recorder receives a scan after its end.
                w.write(lidar, t + 30_000_000, ts.serialize_cdr(msg, PointCloud2.__msgtype__))


if __name__ == "__main__":
    main()
