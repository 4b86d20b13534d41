#!/usr/bin/env bash
# Fuzzes a running `caltag serve` from api/openapi.yaml with schemathesis (a real OpenAPI
# client, not our code): every response must match the document (status, content type,
# schema), no input may produce a 5xx. Usage: run.sh BASE_URL [SECONDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
url="$1"
seconds="${2:-60}"
# positive_data_acceptance is left out: the schema states types and ranges, but not every rule
# a radar configuration must meet (a Doppler region inside the unambiguous band, say), so a
# schema-valid config may rightly be refused with 422.
PYTHONPATH="$here" SCHEMATHESIS_HOOKS=hooks schemathesis run "$root/api/openapi.yaml" \
  --url "$url" \
  --checks all \
  --exclude-checks positive_data_acceptance \
  --max-time "$seconds" \
  --workers 1 \
  --seed 20261213 \
  --request-timeout 30
