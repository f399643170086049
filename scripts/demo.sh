#!/usr/bin/env bash
# Installs what is missing, builds the dualspec tool and runs the demo on generated data.
# Results go to ./out/demo (or the folder given as the first argument).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/out/demo}"
bash "$root/scripts/build.sh" --target dualspec
"$root/build/apps/dualspec" demo --out "$out" --data "$root/data/demo"
