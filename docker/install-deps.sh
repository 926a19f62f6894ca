#!/usr/bin/env bash
# The one list of LLMaterial's build and test dependencies (Debian 12 packages only).
# Used by README.md, .ci/run and docker/Dockerfile. Safe to run again: apt skips what is installed.
#   bash docker/install-deps.sh          build + test dependencies
#   bash docker/install-deps.sh --runtime  only what the daemon needs at run time
set -euo pipefail

build_pkgs=(
  build-essential cmake pkg-config ninja-build
  libeigen3-dev libfftw3-dev
  libboost-dev libboost-system-dev
  nlohmann-json3-dev libsqlite3-dev libspdlog-dev libfmt-dev
  libcli11-dev libpoppler-cpp-dev libexpected-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  zlib1g-dev
)
test_pkgs=(
  python3 python3-numpy        # side-by-side numpy baseline in the benchmark
  poppler-utils                # pdftotext cross-checks in RAG tests
)
runtime_pkgs=(libfftw3-single3 libsqlite3-0 libspdlog1.10 libfmt9 libpoppler-cpp0v5 zlib1g libboost-system1.74.0)

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
export DEBIAN_FRONTEND=noninteractive

if [ "${1:-}" = "--runtime" ]; then
  pkgs=("${runtime_pkgs[@]}")
else
  pkgs=("${build_pkgs[@]}" "${test_pkgs[@]}")
fi

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#pkgs[@]} packages already installed"
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
