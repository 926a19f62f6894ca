#!/usr/bin/env bash
# `llmaterial analyze` against a straightforward numpy implementation of the same steps
# (bench/numpy_analyze.py), measured from outside as issue 8 asks: /usr/bin/time's user+sys CPU
# and max RSS of whole processes on synthetic paper-profile captures of 2, 80 and 320 frames.
# Per-frame cost = (cpu(N) − cpu(2)) / (N − 2), which subtracts process start, config parsing,
# FFTW planning and numpy's import. Both run in the same script, pinned to the same core.
#
#   bench/analyze_e2e.sh [LLMATERIAL_BINARY]   (default: build/server/cli/llmaterial)
#
# Environment: CORE (default 0); REPS (default 3; the minimum CPU of the repetitions is kept);
# DATA (default /tmp/llmaterial-e2e) holds the captures, simulated once (`llmaterial simulate
# --preset paper --frames N`, the ceramic mug kept) and reused; LENGTHS (default "2 80 320").
set -euo pipefail

src="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${1:-$src/build/server/cli/llmaterial}"
core="${CORE:-0}"
reps="${REPS:-3}"
data="${DATA:-/tmp/llmaterial-e2e}"
lengths="${LENGTHS:-2 80 320}"
python="${PYTHON:-/usr/bin/python3}"
echo "== machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg); core $core, $reps repetitions"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1  # one core for numpy's BLAS (after nproc, which obeys it)
mkdir -p "$data"
for n in $lengths; do
  d="$data/p$n"
  if [[ ! -f "$d/objects/ceramic_mug/capture.bin" ]]; then
    echo "== simulating $n frames into $d"
    "$bin" simulate --preset paper --frames "$n" --out "$d" >/dev/null
    for o in "$d"/objects/*; do [[ "$(basename "$o")" == ceramic_mug ]] || rm -rf "$o"; done
  fi
done

# Every run is measured by os.wait4's rusage of the child (user+sys CPU to the microsecond, max
# RSS), which is what /usr/bin/time -v prints (there to 10 ms); REPS runs, the minimum CPU kept.
"$python" - "$bin" "$src" "$data" "$core" "$reps" "$python" $lengths <<'EOF2'
import os, subprocess, sys
binary, src, data, core, reps, python = sys.argv[1:7]
lengths = [int(n) for n in sys.argv[7:]]

# numpy's temporaries are megabytes each: with glibc's default thresholds they are mmapped and
# page-faulted in afresh every frame, which costs numpy about 4x on this VM. "numpy-tuned" keeps
# them in the heap (the mallopt settings the daemon uses, 32 MiB / 256 MiB): the conservative,
# faster baseline, and the one the goal is judged against.
tuned = dict(os.environ, MALLOC_MMAP_THRESHOLD_="33554432", MALLOC_TRIM_THRESHOLD_="268435456")

def run(cmd, env=None):
    p = subprocess.Popen(["taskset", "-c", core] + cmd, stdout=subprocess.DEVNULL, env=env)
    _, status, ru = os.wait4(p.pid, 0)
    if status != 0:
        sys.exit(f"failed ({status}): {' '.join(cmd)}")
    return ru.ru_utime + ru.ru_stime, ru.ru_maxrss

r = {}
print("== label frames cpu_s(user+sys, min of %s) max_rss_mib" % reps)
for n in lengths:
    d = f"{data}/p{n}"
    args = ["--cfg", f"{d}/radar.cfg", "--background", f"{d}/background.bin", f"{d}/objects/ceramic_mug/capture.bin"]
    numpy = [python, f"{src}/bench/numpy_analyze.py", *args]
    cmds = {"llmaterial": ([binary, "analyze", *args, "--json"], None), "numpy": (numpy, None),
            "numpy-tuned": (numpy, tuned)}
    for label, (cmd, env) in cmds.items():
        runs = [run(cmd, env) for _ in range(int(reps))]
        r[(label, n)] = min(runs)
        print(f"{label:10s} {n:5d} {r[(label, n)][0]:8.3f} {r[(label, n)][1] / 1024:8.1f}", flush=True)
lo = lengths[0]
print(f"== per-frame CPU = (cpu(N) - cpu({lo})) / (N - {lo}); a frame of the scene and one of the background each")
for n in lengths[1:]:
    per = {a: (r[(a, n)][0] - r[(a, lo)][0]) / (n - lo) * 1e3 for a in ("llmaterial", "numpy", "numpy-tuned")}
    print(f"N={n:5d}: llmaterial {per['llmaterial']:.3f} ms/frame, numpy {per['numpy']:.3f} (tuned malloc "
          f"{per['numpy-tuned']:.3f}) ms/frame, ratio {per['numpy'] / per['llmaterial']:.1f}x "
          f"(tuned: {per['numpy-tuned'] / per['llmaterial']:.1f}x)")
print("== peak RSS (MiB)")
for n in lengths:
    print(f"N={n:5d}: llmaterial {r[('llmaterial', n)][1] / 1024:.1f}, numpy {r[('numpy', n)][1] / 1024:.1f}, "
          f"numpy-tuned {r[('numpy-tuned', n)][1] / 1024:.1f}")
EOF2
