"""Live answers of a running CalTag service validated against api/openapi.yaml by openapi-core
(an OpenAPI validator we did not write): every route, found and not-found detections, the
export formats and the error codes a client meets.

Usage: openapi_live.py BASE_URL SPEC DATA_DIR
DATA_DIR: radar.json (the radar config), radar_K.npy and lidar_K.pcd for places K = 0..3 (the
tag in view of both), radar_none.npy and lidar_none.pcd (no tag).
Prints one JSON line: how many answers were validated, by route and status.
"""

import collections
import json
import pathlib
import sys
import urllib.error
import urllib.parse
import urllib.request

import yaml
from openapi_core import Config, OpenAPI
from openapi_core.testing import MockRequest, MockResponse

base, spec_path, data_dir = sys.argv[1:4]
data = pathlib.Path(data_dir)
# openapi-core hands an application/yaml body to the schema as bytes and parses application/xml
# into an element tree, so a `type: string` document body would never match: both are read as
# the UTF-8 text they are (the exports' content is checked by their own parsers elsewhere).
as_text = {m: (lambda b: b.decode("utf-8")) for m in ["application/yaml", "application/xml"]}
api = OpenAPI.from_dict(
    yaml.safe_load(pathlib.Path(spec_path).read_text()),
    config=Config(extra_media_type_deserializers=as_text),
)
seen = collections.Counter()
failures = []


def call(method, path, query=None, body=None, content_type=None, want=None, headers=None):
    url = base + path + ("?" + urllib.parse.urlencode(query) if query else "")
    h = dict(headers or {})
    if content_type:
        h["content-type"] = content_type
    req = urllib.request.Request(url, data=body, method=method.upper(), headers=h)
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            status, got, rh = r.status, r.read(), r.headers
    except urllib.error.HTTPError as e:
        status, got, rh = e.code, e.read(), e.headers
    ct = rh.get("content-type", "").split(";")[0]
    request = MockRequest(
        base,
        method.lower(),
        path,
        args=query or {},
        headers=h,
        data=body if body is not None else b"",
        content_type=content_type or "application/json",
    )
    response = MockResponse(got, status_code=status, headers=dict(rh), content_type=ct)
    label = f"{method.upper()} {path_template(path)} {status}"
    try:
        api.validate_response(request, response)
    except Exception as e:  # the validator's own error types differ by failure
        detail = getattr(e, "__cause__", None) or e
        failures.append(f"{label}: {type(e).__name__}: {detail}"[:2000])
    if want is not None and status != want:
        failures.append(f"{label}: wanted {want}: {got[:300]!r}")
    seen[label] += 1
    return status, got


def path_template(path):
    parts = path.split("/")
    if len(parts) > 3 and parts[1] == "v1" and parts[2] == "sessions":
        parts[3] = "{id}"
        if len(parts) > 5 and parts[4] == "correspondences":
            parts[5] = "{k}"
    return "/".join(parts)


def js(b):
    return json.loads(b)


radar = json.loads((data / "radar.json").read_text())
npy, pcd, jt = "application/x-npy", "application/x-pcd", "application/json"

call("get", "/healthz", want=200)
call("get", "/readyz", want=200)
call("get", "/metrics", want=200)

# Sessions: created, listed, read; malformed, wrong media type, invalid, unknown.
s, b = call("post", "/v1/sessions", body=json.dumps({"station": "eol-1", "vehicle": "VIN1", "radar": radar}).encode(), content_type=jt, want=201)
sid = js(b)["id"]
call("post", "/v1/sessions", body=b"{not json", content_type=jt, want=400)
call("post", "/v1/sessions", body=b"{}", content_type="text/plain", want=415)
bad = dict(radar, bandwidth_hz=-1)
call("post", "/v1/sessions", body=json.dumps({"station": "eol-1", "radar": bad}).encode(), content_type=jt, want=422)
call("post", "/v1/sessions", body=json.dumps({"station": "eol-1", "id": sid, "radar": radar}).encode(), content_type=jt, want=409)
call("get", "/v1/sessions", want=200)
call("get", "/v1/sessions", query={"station": "eol-1", "limit": "1"}, want=200)
call("get", f"/v1/sessions/{sid}", want=200)
call("get", "/v1/sessions/nobody", want=404)

# Before any solve: no extrinsics, and a solve without pairs is degenerate.
call("get", f"/v1/sessions/{sid}/extrinsics", want=404)
call("post", f"/v1/sessions/{sid}/solve", body=b"{}", content_type=jt, want=422)

# Uploads: found at four places, not found, malformed, too short, wrong media type.
for k in range(4):
    call("post", f"/v1/sessions/{sid}/radar", query={"position": str(k), "timestamp": str(10.0 * k)}, body=(data / f"radar_{k}.npy").read_bytes(), content_type=npy, want=200)
    call("post", f"/v1/sessions/{sid}/lidar", query={"position": str(k), "timestamp": str(10.0 * k)}, body=(data / f"lidar_{k}.pcd").read_bytes(), content_type=pcd, want=200)
call("post", f"/v1/sessions/{sid}/radar", query={"position": "9"}, body=(data / "radar_none.npy").read_bytes(), content_type=npy, want=422)
call("post", f"/v1/sessions/{sid}/lidar", query={"position": "9"}, body=(data / "lidar_none.pcd").read_bytes(), content_type=pcd, want=422)
call("post", f"/v1/sessions/{sid}/radar", body=b"\x93NUMPY\x01\x00", content_type=npy, want=422)
call("post", f"/v1/sessions/{sid}/radar", body=b"\x00" * 1000, content_type="application/octet-stream", want=422)
call("post", f"/v1/sessions/{sid}/lidar", body=b"hello", content_type="text/plain", want=415)
call("post", f"/v1/sessions/{sid}/radar", query={"position": "x"}, body=b"", content_type=npy, want=400)
call("post", f"/v1/sessions/{sid}/radar", query={"position": "0"}, body=(data / "radar_0.npy").read_bytes(), content_type=npy, headers={"Idempotency-Key": "k-1"}, want=200)
call("post", f"/v1/sessions/{sid}/radar", query={"position": "1"}, body=(data / "radar_1.npy").read_bytes(), content_type=npy, headers={"Idempotency-Key": "k-1"}, want=409)

call("get", f"/v1/sessions/{sid}/detections", want=200)
call("get", f"/v1/sessions/{sid}/detections", query={"sensor": "radar"}, want=200)
call("get", f"/v1/sessions/{sid}/detections", query={"sensor": "sonar"}, want=400)
call("get", f"/v1/sessions/{sid}/correspondences", want=200)
call("patch", f"/v1/sessions/{sid}/correspondences/9", body=json.dumps({"excluded": True}).encode(), content_type=jt, want=200)
call("patch", f"/v1/sessions/{sid}/correspondences/77", body=json.dumps({"excluded": True}).encode(), content_type=jt, want=404)
call("delete", f"/v1/sessions/{sid}/correspondences/9", want=204)

# Solves: good, a bad override; the exports in every format; an unknown format.
call("post", f"/v1/sessions/{sid}/solve", body=b"{}", content_type=jt, want=200)
call("post", f"/v1/sessions/{sid}/solve", body=json.dumps({"protocol_repeats": 10**12}).encode(), content_type=jt, want=422)
call("get", f"/v1/sessions/{sid}/extrinsics", want=200)
call("get", f"/v1/sessions/{sid}/extrinsics", query={"parent": "base_link", "child": "front_radar"}, want=200)
for fmt in ["yaml", "urdf", "tf", "tf-params", "autoware"]:
    call("get", f"/v1/sessions/{sid}/extrinsics/{fmt}", want=200)
call("get", f"/v1/sessions/{sid}/extrinsics/urdf", query={"parent": "/bad"}, want=400)
call("get", f"/v1/sessions/{sid}/extrinsics", query={"format": "xml"}, want=400)

call("delete", f"/v1/sessions/{sid}", want=204)
call("get", f"/v1/sessions/{sid}", want=404)

print(json.dumps({"validated": sum(seen.values()), "answers": dict(seen), "failures": failures}))
sys.exit(1 if failures else 0)
