#!/usr/bin/env bash
# Runs the per-frame chain benchmark in C++ (Google Benchmark) and in numpy side by side, both
# pinned to the same core, and prints ms/frame and the ratio.
#
#   bench/run_bench.sh [BUILD_DIR]        (default: ../build-bench next to the source tree)
#
# Environment: CORE (default 0) = the core both run on; REPS (default 5) = benchmark
# repetitions (the median is reported); NP_FRAMES (default 300) = numpy timed frames.
set -euo pipefail

src="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$src/../build-bench}"
core="${CORE:-0}"
reps="${REPS:-5}"
np_frames="${NP_FRAMES:-300}"
python="${PYTHON:-/usr/bin/python3}"

if [[ ! -x "$build/bench/llmaterial_bench" ]] || [[ -n "$(find "$src/dsp" "$src/bench" -newer "$build/bench/llmaterial_bench" -name '*.[ch]pp' -print -quit)" ]]; then
  echo "== building llmaterial_bench in $build"
  cmake -S "$src" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$build" --target llmaterial_bench >/dev/null
fi

echo "== machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1  # one core for numpy's BLAS too (set after nproc, which obeys it)
echo "== C++ (core $core, median of $reps repetitions)"
json="$(mktemp)"
trap 'rm -f "$json"' EXIT
taskset -c "$core" "$build/bench/llmaterial_bench" --print_result --benchmark_repetitions="$reps" \
  --benchmark_report_aggregates_only=true --benchmark_out="$json" --benchmark_out_format=json | grep -E 'target|median'
echo "== numpy (core $core, $np_frames frames)"
np_out="$(taskset -c "$core" "$python" "$src/bench/numpy_chain.py" --frames "$np_frames" --json)"
"$python" - "$json" "$np_out" <<'EOF'
import json, sys
bench = json.load(open(sys.argv[1]))
cpp = next(b for b in bench["benchmarks"] if b["name"].startswith("BM_FullChain") and b.get("aggregate_name") == "median")
unit = {"ms": 1.0, "us": 1e-3, "ns": 1e-6}[cpp["time_unit"]]
cpp_ms = cpp["real_time"] * unit
np_res = json.loads(sys.argv[2])
print(f"numpy target: range {np_res['range_m']:.4f} m, angle capon {np_res['angle_capon_deg']:.3f} deg, "
      f"snr {np_res['snr_db']:.2f} dB, detections {np_res['detections']}")
cpp_cpu_ms = cpp["cpu_time"] * unit
print(f"C++   full chain: {cpp_ms:.3f} ms/frame (median; CPU time {cpp_cpu_ms:.3f})")
print(f"numpy full chain: {np_res['median_ms']:.3f} ms/frame (median; mean {np_res['mean_ms']:.3f}; CPU time "
      f"{np_res['cpu_median_ms']:.3f}), numpy {np_res['numpy']}")
print(f"ratio numpy/C++: {np_res['median_ms'] / cpp_ms:.1f}x (CPU time: {np_res['cpu_median_ms'] / cpp_cpu_ms:.1f}x)")
EOF
