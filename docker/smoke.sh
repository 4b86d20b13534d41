#!/usr/bin/env bash
# Smoke test of a built caltag image: the container becomes healthy, runs as uid 10001, takes a
# simulated calibration (4 positions of radar and LiDAR) over HTTP and solves it to the
# simulated pose, stops cleanly on SIGTERM, and a new container on the same volume still has
# every detection. A Zenoh client on the host (tests/interop/zenoh_client.py, eclipse-zenoh)
# then runs the same calibration through the container's published Zenoh port. With a
# PostgreSQL URL it runs the HTTP walk again against that database (the container on the host
# network).
#
#   docker build -f docker/Dockerfile -t caltag .
#   bash docker/smoke.sh [IMAGE] [postgres://user@127.0.0.1:5432/db]
#
# SMOKE_PYTHON: a python with numpy, eclipse-zenoh and rosbags (.ci/requirements.txt), e.g.
# the CI venv /var/tmp/caltag-ci-venv/bin/python.
set -euo pipefail
cd "$(dirname "$0")/.."

image=${1:-caltag}
pg_url=${2:-}
port=18080
zenoh_port=17447
python=${SMOKE_PYTHON:-python3}
"$python" -c 'import zenoh, numpy, rosbags' 2>/dev/null \
  || { echo "smoke: $python lacks zenoh/numpy/rosbags: pip install -r .ci/requirements.txt" >&2; exit 1; }
name=caltag-smoke
volume=caltag-smoke-data
work=$(mktemp -d)
# The pose the simulated frames are taken from: what the solve must recover.
pose_x=0.8 pose_y=-0.3 pose_yaw_deg=4

cleanup() {
  docker rm -f "$name" >/dev/null 2>&1 || true
  docker volume rm "$volume" >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
cleanup_now() { docker rm -f "$name" >/dev/null 2>&1 || true; }
fail() { echo "smoke: FAIL: $*" >&2; docker logs --tail 40 "$name" >&2 2>/dev/null || true; exit 1; }

caltag_cli() {
  docker run --rm --user "$(id -u):$(id -g)" -v "$work:/work" -w /work --entrypoint caltag "$image" "$@"
}

wait_healthy() {
  for _ in $(seq 60); do
    case $(docker inspect -f '{{.State.Health.Status}}' "$name" 2>/dev/null || echo gone) in
      healthy) return 0 ;;
      gone) fail "container exited before it became healthy" ;;
    esac
    sleep 1
  done
  fail "not healthy after 60 s"
}

start() { # start EXTRA_DOCKER_ARGS...
  docker run -d --name "$name" -v "$volume:/var/lib/caltag" -e CALTAG_INSECURE=true \
    --health-interval 2s "$@" "$image" >/dev/null
  wait_healthy
}

api() { # api METHOD PATH [curl args...]
  local method=$1 path=$2
  shift 2
  curl -fsS -X "$method" "http://127.0.0.1:$port$path" "$@"
}

check_pose() { # check_pose LABEL SOLUTION.json
  # Loose bounds: this checks that the container works end to end; accuracy against the
  # Cramér–Rao bound is tests/radar_tag.rs's job (4 positions here give centimetre-level fits).
  jq -e --argjson x "$pose_x" --argjson y "$pose_y" --argjson yaw "$pose_yaw_deg" '
    (.x_m - $x | fabs) < 0.05 and (.y_m - $y | fabs) < 0.05
    and ((.yaw_rad * 180 / 3.141592653589793) - $yaw | fabs) < 1' "$2" >/dev/null \
    || fail "$1: solve did not recover the pose: $(jq -c '{x_m, y_m, yaw_rad}' "$2")"
  echo "smoke: $1: solved $(jq -c '{x_m, y_m, yaw_rad, rmse_m}' "$2")" >&2
}

walk() { # walk LABEL: create a session, upload 4 positions, solve, check the pose
  local label=$1
  [ "$(docker exec "$name" id -u)" = 10001 ] || fail "$label: the service does not run as uid 10001"
  local sid
  sid=$(api POST /v1/sessions -H 'content-type: application/json' \
    -d "{\"station\": \"smoke\", \"radar\": $(cat "$frames/radar.json")}" | jq -r .id)
  for k in 0 1 2 3; do
    api POST "/v1/sessions/$sid/radar?position=$k" -H 'content-type: application/x-npy' \
      --data-binary "@$frames/radar_${k}_1.npy" | jq -e '.xy_m != null' >/dev/null \
      || fail "$label: radar $k not found"
    api POST "/v1/sessions/$sid/lidar?position=$k" -H 'content-type: application/x-npy' \
      --data-binary "@$frames/lidar_${k}_1.npy" | jq -e '.xy_m != null' >/dev/null \
      || fail "$label: lidar $k not found"
  done
  api POST "/v1/sessions/$sid/solve" -H 'content-type: application/json' -d '{}' >"$work/solution.json"
  check_pose "$label" "$work/solution.json"
  echo "$sid"
}

# The frames: simulated by the image's own CLI, a tag at four places seen from the pose, named
# as tests/interop/zenoh_client.py reads them (radar_K_F.npy, lidar_K_F.npy, radar.json), so
# the HTTP and Zenoh walks send the same files.
places=("4,1.5" "6,-1" "8,2" "10,-2")
frames=$work/frames
mkdir -p "$frames"
for k in 0 1 2 3; do
  extra=()
  [ "$k" = 0 ] && extra=(--config-out frames/radar.json)
  caltag_cli simulate radar --scene cluttered --target tag --at "${places[$k]}" \
    --pose "$pose_x,$pose_y,$pose_yaw_deg" --seed "$((k + 1))" -o "frames/radar_${k}_1.npy" \
    "${extra[@]}" >/dev/null
  caltag_cli simulate lidar --scene cluttered --target tag --at "${places[$k]}" \
    --seed "$((k + 1))" --format npy -o "frames/lidar_${k}_1.npy" >/dev/null
done

# Embedded store on the volume.
start -p "127.0.0.1:$port:8080"
sid=$(walk embedded)
detections=$(api GET "/v1/sessions/$sid/detections" | jq length)
[ "$detections" = 8 ] || fail "expected 8 stored detections, found $detections"
docker stop -t 20 "$name" >/dev/null
code=$(docker inspect -f '{{.State.ExitCode}}' "$name")
[ "$code" = 0 ] || fail "SIGTERM: exit code $code, expected a clean 0"
cleanup_now
start -p "127.0.0.1:$port:8080"
after=$(api GET "/v1/sessions/$sid/detections" | jq length)
[ "$after" = 8 ] || fail "after a restart on the same volume: $after detections, expected 8"
api GET "/v1/sessions/$sid/extrinsics/urdf" | grep -q '<joint' || fail "no URDF extrinsics after restart"
echo "smoke: embedded: clean stop, restart kept all 8 detections and the solution"

# Zenoh from outside the container: the image listens on every interface (CALTAG_ZENOH_LISTEN).
cleanup_now
start -p "127.0.0.1:$port:8080" -p "127.0.0.1:$zenoh_port:7447"
timeout 300 "$python" tests/interop/zenoh_client.py "tcp/127.0.0.1:$zenoh_port" smoke zenoh-walk \
  "$frames" >"$work/zenoh-solution.json" || fail "zenoh: the client failed"
check_pose zenoh "$work/zenoh-solution.json"
zenoh_detections=$(api GET /v1/sessions/zenoh-walk/detections | jq length)
[ "$zenoh_detections" = 8 ] || fail "zenoh: $zenoh_detections detections stored, expected 8"
cleanup_now

if [ -n "$pg_url" ]; then
  start --network host -e CALTAG_LISTEN="127.0.0.1:$port" -e CALTAG_DATABASE_URL="$pg_url" \
    -e CALTAG_ZENOH=false --health-cmd "curl -fsS http://127.0.0.1:$port/readyz"
  walk postgres >/dev/null
  cleanup_now
fi
echo "smoke: PASS"
