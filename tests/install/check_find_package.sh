#!/usr/bin/env bash
# Installs the build tree into a scratch prefix and builds a consumer project against it with
# find_package(dualspec): the exported package must be usable on its own.
set -euo pipefail
build_dir="$1"; source_dir="$2"
scratch="$build_dir/test_scratch/install_find_package"
rm -rf "$scratch" && mkdir -p "$scratch"
cmake --install "$build_dir" --prefix "$scratch/prefix" >/dev/null
cmake -S "$source_dir/tests/install/consumer" -B "$scratch/build" \
  -DCMAKE_PREFIX_PATH="$scratch/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$scratch/build" >/dev/null
"$scratch/build/consumer" "$source_dir/data/demo/camchain.yaml"
test -x "$scratch/prefix/bin/dualspec"
"$scratch/prefix/bin/dualspec" help >/dev/null
echo "find_package(dualspec) consumer built and ran"
