// Per-frame chain on the paper profile (256 samples × 96 chirps × 4 RX): decode one frame of
// bytes → range FFT → background subtraction → Doppler FFT → RD map → CFAR → target selection,
// sub-bin range, Capon + Bartlett DoA, SNR → RA map (the decode is fused into the windowing pass:
// frame_processor::process_capture). bench/numpy_chain.py does the same steps
// on the same synthetic scene (parameters below are mirrored there); bench/run_bench.sh runs
// both pinned to one core. `llmaterial_bench --print_result` prints the measured target (both
// programs print it, so their outputs can be compared).
#include <benchmark/benchmark.h>

#include <cmath>
#include <complex>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/radar_config.hpp"

using namespace llmaterial::dsp;

namespace {

constexpr double pi = 3.14159265358979323846;

// formats.md §3.5 (the shipped config/iwr6843isk_paper.cfg, RF lines only).
constexpr const char* paper_cfg_text = R"(sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 7 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
lowPower 0 0
profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 158
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
chirpCfg 2 2 0 0 0 0 0 2
frameCfg 0 2 32 0 100 1 0
lvdsStreamCfg -1 0 1 0
sensorStart
)";

struct point {
  double range_m, velocity_mps, angle_deg, amplitude;  // amplitude in ADC counts
};
// Scene (mirrored in numpy_chain.py): static clutter in both captures, three objects in the scene.
const std::vector<point> clutter{{0.62, 0.0, 0.0, 200.0}, {4.40, 0.0, 35.0, 60.0}};
const std::vector<point> objects{{1.2345, 0.0, 8.0, 40.0}, {2.71, 0.0, -25.0, 25.0}, {3.55, 1.52, 15.0, 20.0}};
constexpr double noise_var = 100.0;  // complex noise variance, ADC counts²
constexpr int background_frames = 4;

radar_cube synthesize(const radar_config& cfg, int frames, const std::vector<point>& pts, unsigned seed) {
  const auto& d = cfg.derived;
  radar_cube cube(frames, d.num_loops, d.num_virtual, d.num_samples);
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, std::sqrt(noise_var / 2));
  for (int f = 0; f < frames; ++f)
    for (int l = 0; l < d.num_loops; ++l)
      for (int v = 0; v < d.num_virtual; ++v) {
        const auto& ch = cfg.channels[static_cast<std::size_t>(v)];
        const double t = l * d.loop_period_s + ch.slot * d.chirp_period_s;
        for (int n = 0; n < d.num_samples; ++n) {
          std::complex<double> x(g(rng), g(rng));
          for (const auto& p : pts) {
            const double bin = p.range_m / d.range_bin_m;
            x += std::polar(p.amplitude, 2 * pi * bin * n / d.num_samples + 4 * pi * p.velocity_mps * t / d.wavelength_m -
                                             2 * pi * ch.x_m * std::sin(p.angle_deg * pi / 180) / d.wavelength_m);
          }
          cube.at(f, l, v, n) = cfloat(x);
        }
      }
  return cube;
}

struct fixture {
  radar_config cfg;
  capture_layout layout;
  std::vector<std::byte> frame_bytes;
  std::vector<cfloat> frame;
  background_model background;
  frame_processor fp;
};

fixture& shared() {
  static fixture f = [] {
    auto cfg = parse_radar_config(paper_cfg_text, "paper.cfg");
    if (!cfg) {
      std::fprintf(stderr, "cfg: %s\n", cfg.error().message.c_str());
      std::abort();
    }
    capture_layout layout;  // raw 2-lane, I first (what mmWave Studio records)
    layout.iq = iq_order::i_first;
    auto with_clutter = objects;
    with_clutter.insert(with_clutter.end(), clutter.begin(), clutter.end());
    const auto scene = synthesize(*cfg, 1, with_clutter, 1);
    const auto empty = synthesize(*cfg, background_frames, clutter, 2);
    // Both go through int16 bytes, as a real capture would.
    auto bytes = encode_capture(scene, *cfg, layout);
    auto bg_bytes = encode_capture(empty, *cfg, layout);
    auto bg_decoded = decode_capture(bg_bytes, *cfg, layout);
    if (bytes.size() != cfg->derived.bytes_per_frame || !bg_decoded) std::abort();
    auto bg = build_background_model(bg_decoded->cube, *cfg);
    processing_options o;
    o.fftw_measure = true;
    auto fp = frame_processor::create(*cfg, o, &*bg);
    if (!bg || !fp) std::abort();
    std::vector<cfloat> frame(scene.frame_size());
    return fixture{*cfg, layout, std::move(bytes), std::move(frame), std::move(*bg), std::move(*fp)};
  }();
  return f;
}

frame_measurement run_chain(fixture& f) {
  // decode_frame + process in one pass over the bytes (frame_processor::process_capture).
  auto clipped = f.fp.process_capture(f.frame_bytes, f.layout);
  if (!clipped) std::abort();
  auto cell = f.fp.select_target(target_window{});
  if (!cell) std::abort();
  auto m = f.fp.measure(*cell);
  f.fp.compute_ra_map();
  return m;
}

void BM_FullChain(benchmark::State& state) {
  auto& f = shared();
  for (auto _ : state) {
    auto m = run_chain(f);
    benchmark::DoNotOptimize(m);
    benchmark::DoNotOptimize(f.fp.ra_map().values.data());
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_FullChain)->Unit(benchmark::kMillisecond)->MinTime(2.0);

// decode_frame alone (the full chain fuses it into process_capture; shown for reference).
void BM_Decode(benchmark::State& state) {
  auto& f = shared();
  for (auto _ : state) {
    auto r = decode_frame(f.frame_bytes, f.cfg, f.layout, f.frame);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_Decode)->Unit(benchmark::kMicrosecond);

// Decode + range FFT + background + Doppler FFT + RD map + CFAR (+ detection angles): the
// process_capture call of the full chain.
void BM_DecodeAndProcess(benchmark::State& state) {
  auto& f = shared();
  for (auto _ : state) {
    auto r = f.fp.process_capture(f.frame_bytes, f.layout);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_DecodeAndProcess)->Unit(benchmark::kMicrosecond);

// The same on an already decoded frame (process(), as pipeline.cpp calls it).
void BM_Process(benchmark::State& state) {
  auto& f = shared();
  (void)decode_frame(f.frame_bytes, f.cfg, f.layout, f.frame);
  for (auto _ : state) {
    auto r = f.fp.process(f.frame);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_Process)->Unit(benchmark::kMicrosecond);

// Selection + sub-bin range + Capon/Bartlett DoA + SNR.
void BM_SelectAndMeasure(benchmark::State& state) {
  auto& f = shared();
  (void)decode_frame(f.frame_bytes, f.cfg, f.layout, f.frame);
  (void)f.fp.process(f.frame);
  for (auto _ : state) {
    auto cell = f.fp.select_target(target_window{});
    auto m = f.fp.measure(*cell);
    benchmark::DoNotOptimize(m);
  }
}
BENCHMARK(BM_SelectAndMeasure)->Unit(benchmark::kMicrosecond);

void BM_RaMap(benchmark::State& state) {
  auto& f = shared();
  (void)decode_frame(f.frame_bytes, f.cfg, f.layout, f.frame);
  (void)f.fp.process(f.frame);
  for (auto _ : state) {
    f.fp.compute_ra_map();
    benchmark::DoNotOptimize(f.fp.ra_map().values.data());
  }
}
BENCHMARK(BM_RaMap)->Unit(benchmark::kMicrosecond);

void print_result() {
  auto& f = shared();
  const auto m = run_chain(f);
  std::printf("C++ target: range %.4f m, velocity %.3f m/s, angle capon %.3f deg bartlett %.3f deg, snr %.2f dB, "
              "noise cells %d, detections %zu\n",
              m.range_m, m.velocity_mps, m.angle_capon_deg, m.angle_bartlett_deg, m.snr_db, m.noise_cells,
              f.fp.detections().size());
}

}  // namespace

int main(int argc, char** argv) {
  bool print = false;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--print_result") == 0) print = true; else args.push_back(argv[i]);
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (print) print_result();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
