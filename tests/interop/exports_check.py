"""The service's extrinsic exports read by their users' own parsers, then applied to the
session's stored correspondences: each format's transform must map every radar position onto
its LiDAR position with the residual the solve reported.

- urdf: yourdfpy (a URDF loader) builds the robot; the fixed joint's transform is read from its
  scene graph.
- tf: the command line split by shlex and read as tf2_ros static_transform_publisher reads its
  flags (--x --y --z --qx --qy --qz --qw --frame-id --child-frame-id).
- tf-params: a ROS 2 parameters file (PyYAML), `translation.*` and `rotation.*` under
  `/**: ros__parameters`.
- autoware: sensor_kit_calibration.yaml (PyYAML): parent → child → x y z roll pitch yaw.
- json: the 4x4 matrix and the quaternion.

Usage: exports_check.py BASE_URL SESSION PARENT CHILD Z
Prints one JSON line: the largest mapping error against the solve's residuals, per format.
"""

import io
import json
import shlex
import sys
import urllib.request

import numpy as np
import yaml
import yourdfpy

base, session, parent, child, z = sys.argv[1:6]
z = float(z)


def get(path):
    with urllib.request.urlopen(f"{base}/v1/sessions/{session}/{path}") as r:
        return r.read().decode(), dict(r.headers)


def quat_matrix(qx, qy, qz, qw):
    return np.array(
        [
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
        ]
    )


def rpy_matrix(roll, pitch, yaw):
    # Fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll), as URDF and tf2 take rpy.
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def homogeneous(rot, t):
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = t
    return m


frames = f"parent={parent}&child={child}"
transforms = {}
verdicts = {}

text, headers = get(f"extrinsics/urdf?{frames}")
verdicts["urdf"] = headers.get("caltag-verdict")
robot = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False, build_scene_graph=True)
assert [j for j in robot.joint_names] == [f"{parent}_to_{child}"], robot.joint_names
assert set(robot.link_map) == {parent, child}, list(robot.link_map)
assert robot.joint_map[f"{parent}_to_{child}"].type == "fixed"
transforms["urdf"] = robot.get_transform(frame_to=child, frame_from=parent)

text, headers = get(f"extrinsics/tf?{frames}")
verdicts["tf"] = headers.get("caltag-verdict")
line = [l for l in text.splitlines() if l.startswith("ros2 run")][0]
words = shlex.split(line)
assert words[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"], words
flags = dict(zip(words[4::2], words[5::2]))
assert set(flags) == {"--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw", "--frame-id", "--child-frame-id"}, flags
assert (flags["--frame-id"], flags["--child-frame-id"]) == (parent, child)
transforms["tf"] = homogeneous(
    quat_matrix(*(float(flags[k]) for k in ["--qx", "--qy", "--qz", "--qw"])),
    [float(flags[k]) for k in ["--x", "--y", "--z"]],
)

text, headers = get(f"extrinsics/tf-params?{frames}")
verdicts["tf-params"] = headers.get("caltag-verdict")
p = yaml.safe_load(text)["/**"]["ros__parameters"]
assert (p["frame_id"], p["child_frame_id"]) == (parent, child)
transforms["tf-params"] = homogeneous(
    quat_matrix(*(p["rotation"][k] for k in "xyzw")), [p["translation"][k] for k in "xyz"]
)

text, headers = get(f"extrinsics/autoware?{frames}")
verdicts["autoware"] = headers.get("caltag-verdict")
a = yaml.safe_load(text)[parent][child]
transforms["autoware"] = homogeneous(rpy_matrix(a["roll"], a["pitch"], a["yaw"]), [a["x"], a["y"], a["z"]])

text, headers = get(f"extrinsics?{frames}")
verdicts["json"] = headers.get("caltag-verdict")
sol = json.loads(text)
t = sol["transform"]
assert (t["parent_frame"], t["child_frame"]) == (parent, child)
assert t["estimated"] == ["x", "y", "yaw"] and t["z_source"] == "configured", t
transforms["json"] = np.array(t["matrix"])
q = homogeneous(quat_matrix(*t["quaternion_xyzw"]), t["translation_m"])
assert np.allclose(q, transforms["json"], atol=1e-12), (q, t["matrix"])

text, headers = get(f"extrinsics/yaml?{frames}")
verdicts["yaml"] = headers.get("caltag-verdict")
y = yaml.safe_load(text)
assert y["verdict"] == ("pass" if sol["verdict"]["pass"] else "fail"), y["verdict"]
assert (y["parent_frame"], y["child_frame"]) == (parent, child), y
transforms["yaml"] = homogeneous(
    quat_matrix(*(y["quaternion"][k] for k in "xyzw")), [y["translation"][k] for k in "xyz"]
)

want = "pass" if sol["verdict"]["pass"] else "fail"
assert all(v == want for v in verdicts.values()), verdicts

corr = {c["position"]: c for c in json.loads(get("correspondences")[0])}
worst = {}
for name, m in transforms.items():
    assert abs(m[2, 3] - z) < 1e-9, (name, m[2, 3], z)
    err = 0.0
    for pos, residual in zip(sol["positions"], sol["residuals_m"]):
        c = corr[pos]
        radar = np.array([c["radar"]["x_m"], c["radar"]["y_m"], 0.0, 1.0])
        mapped = m @ radar
        d = np.hypot(mapped[0] - c["lidar"]["x_m"], mapped[1] - c["lidar"]["y_m"])
        err = max(err, abs(d - residual))
    worst[name] = err
print(json.dumps({"worst_mismatch_m": worst, "verdict": want, "pairs": len(sol["positions"])}))
