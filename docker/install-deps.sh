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
  chromium                     # the browser tests of the dashboard (tests/browser, playwright-core drives it)
)
# Node.js and npm run the browser tests; any install that provides the commands will do (Debian's
# nodejs + npm, or NodeSource's nodejs, which bundles npm and conflicts with Debian's npm package).
node_pkgs=(nodejs npm)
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
if [ "${1:-}" != "--runtime" ]; then
  command -v node >/dev/null 2>&1 || missing+=("${node_pkgs[0]}")
  command -v npm >/dev/null 2>&1 || missing+=("${node_pkgs[1]}")
fi
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#pkgs[@]} packages already installed"
else
  echo "install-deps: installing ${missing[*]}"
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
if [ "${1:-}" = "--runtime" ]; then exit 0; fi

# The browser tests' npm packages (playwright-core, axe-core), exactly as locked. Skipped when
# node_modules already holds this lockfile's install.
browser_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/tests/browser"
if [ -f "$browser_dir/package-lock.json" ]; then
  lock_sum="$(sha256sum "$browser_dir/package-lock.json" | cut -d' ' -f1)"
  stamp="$browser_dir/node_modules/.llmaterial-lock-sha256"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$lock_sum" ]; then
    echo "install-deps: tests/browser npm packages already installed"
  else
    echo "install-deps: npm ci in tests/browser"
    as_user=()
    # under sudo, install as the calling user so that the checkout does not get root-owned files
    if [ "$(id -u)" -eq 0 ] && [ -n "${SUDO_USER:-}" ] && [ "$SUDO_USER" != root ]; then as_user=(sudo -u "$SUDO_USER" -H); fi
    (cd "$browser_dir" && "${as_user[@]}" npm ci --no-audit --no-fund --loglevel=error)
    "${as_user[@]}" sh -c 'echo "$1" > "$2"' sh "$lock_sum" "$stamp"
  fi
fi
