// Captures flow frame by frame: from files (a `_Raw_N` set split anywhere), from memory (uploads)
// and as live frames (frame_analyzer) — the same numbers as each other and as the decoded cube.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <fstream>
#include <span>
#include <vector>

#include <unistd.h>

#include "llmaterial/dsp/target.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/frame_analyzer.hpp"
#include "llmaterial/sim/scene_json.hpp"
#include "pipeline_helpers.hpp"

namespace fs = std::filesystem;
using namespace llmaterial;
using namespace llmaterial::pipeline;
using nlohmann::json;

namespace {

fs::path fresh_dir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("llmaterial-stream-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::vector<std::byte> slurp(const fs::path& p) {
  auto b = read_file_bytes(p);
  EXPECT_TRUE(b) << b.error();
  return b ? *b : std::vector<std::byte>{};
}

void write(const fs::path& p, std::span<const std::byte> bytes) {
  ASSERT_TRUE(write_file_atomic(p, bytes.data(), bytes.size()));
}

// The analysis JSON without what legitimately differs between two runs of the same numbers: the
// capture's name and files.
json numbers_of(const analysis& a) {
  json j = analysis_to_json(a);
  j["capture"].erase("file");
  j["capture"].erase("files");
  return j;
}

// A calibration-preset dataset (63 mm sphere at 1 m) with its background, written once.
struct dataset {
  fs::path dir;
  dsp::radar_config cfg;
};

const dataset& sphere_dataset() {
  static const dataset d = [] {
    dataset out;
    out.dir = fresh_dir("sphere");
    auto spec = sim::preset_scene("calibration");
    EXPECT_TRUE(spec) << spec.error();
    auto ds = sim::write_dataset(*spec, out.dir);
    EXPECT_TRUE(ds) << ds.error();
    auto cfg = read_config(out.dir / "radar.cfg");
    EXPECT_TRUE(cfg) << cfg.error().text();
    out.cfg = *cfg;
    return out;
  }();
  return d;
}

capture_data in_memory(std::vector<std::byte> bytes, std::string name) {
  capture_data c;
  c.bytes = std::move(bytes);
  c.name = std::move(name);
  return c;
}

}  // namespace

TEST(Streaming, RawSetSplitInsideFramesEqualsOneFileMemoryAndCube) {
  const auto& d = sphere_dataset();
  const auto bytes = slurp(d.dir / "capture.bin");
  const std::size_t bpf = d.cfg.derived.bytes_per_frame;
  ASSERT_GE(bytes.size(), 3 * bpf);
  // Three parts, split inside a frame and inside a chirp (as DCA1000EVM_CLI's maxRecFileSize does).
  const fs::path dir = fresh_dir("rawset");
  const std::size_t cut1 = bpf + 12346, cut2 = 2 * bpf + 1;
  write(dir / "scene_Raw_0.bin", std::span(bytes).first(cut1));
  write(dir / "scene_Raw_1.bin", std::span(bytes).subspan(cut1, cut2 - cut1));
  write(dir / "scene_Raw_2.bin", std::span(bytes).subspan(cut2));

  test::file_request req;
  req.cfg = d.dir / "radar.cfg";
  req.background = d.dir / "background.bin";
  req.capture = d.dir / "capture.bin";
  req.maps_dir = dir / "maps_one";
  auto one = test::analyze_files(req);
  ASSERT_TRUE(one) << one.error().text();
  req.capture = dir / "scene_Raw_0.bin";
  req.maps_dir = dir / "maps_set";
  auto set = test::analyze_files(req);
  ASSERT_TRUE(set) << set.error().text();
  ASSERT_EQ(set->capture.files.size(), 3u);
  EXPECT_EQ(numbers_of(*set), numbers_of(*one));
  EXPECT_EQ(set->maps->rd.values, one->maps->rd.values);
  EXPECT_EQ(set->maps->ra.values, one->maps->ra.values);

  // The same bytes as an upload (in memory).
  auto bg = read_capture(d.dir / "background.bin");
  ASSERT_TRUE(bg);
  const capture_data upload = in_memory(bytes, "capture.bin");
  analyze_options o;
  o.background = &*bg;
  o.maps = true;
  auto mem = analyze(d.cfg, upload, o);
  ASSERT_TRUE(mem) << mem.error().text();
  EXPECT_EQ(numbers_of(*mem), numbers_of(*one));
  EXPECT_EQ(mem->maps->rd.values, one->maps->rd.values);

  // And the cube path: decode everything, then measure_target over the cube.
  auto cube = decode(upload, d.cfg, {});
  ASSERT_TRUE(cube) << cube.error().text();
  auto bg_cube = decode(*bg, d.cfg, {});
  ASSERT_TRUE(bg_cube);
  auto model = dsp::build_background_model(bg_cube->cube, d.cfg);
  ASSERT_TRUE(model);
  dsp::target_options to;
  auto t = dsp::measure_target(cube->cube, d.cfg, to, &*model);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(t->range_m, one->target.range_m);
  EXPECT_EQ(t->angle_deg, one->target.angle_deg);
  EXPECT_EQ(t->snr_linear, one->target.snr_linear);
  EXPECT_EQ(t->peak_power, one->target.peak_power);
  EXPECT_EQ(t->noise_power, one->target.noise_power);
  EXPECT_EQ(cube->report.clipped_samples, one->capture.report.clipped_samples);
  EXPECT_EQ(cube->report.total_components, one->capture.report.total_components);
  EXPECT_EQ(cube->report.frames, one->capture.report.frames);
}

TEST(Streaming, TruncatedFinalFrameFromFilesIsReportedAsBefore) {
  const auto& d = sphere_dataset();
  auto bytes = slurp(d.dir / "capture.bin");
  const std::size_t bpf = d.cfg.derived.bytes_per_frame;
  bytes.resize(2 * bpf + bpf / 2 + 6);  // two frames and half of one, mid-chirp
  const fs::path dir = fresh_dir("truncated");
  write(dir / "cut_Raw_0.bin", std::span(bytes).first(bpf + 7));
  write(dir / "cut_Raw_1.bin", std::span(bytes).subspan(bpf + 7));
  test::file_request req;
  req.cfg = d.dir / "radar.cfg";
  req.capture = dir / "cut_Raw_0.bin";
  auto a = test::analyze_files(req);
  ASSERT_TRUE(a) << a.error().text();
  auto cube = decode(in_memory(bytes, "x"), d.cfg, {});
  ASSERT_TRUE(cube);
  const auto& r = a->capture.report;
  EXPECT_EQ(r.frames, 2u);
  EXPECT_EQ(r.frames, cube->report.frames);
  EXPECT_EQ(r.bytes_in, bytes.size());
  EXPECT_EQ(r.dropped_bytes, bpf / 2 + 6);
  EXPECT_EQ(r.dropped_bytes, cube->report.dropped_bytes);
  EXPECT_EQ(r.dropped_chirps, cube->report.dropped_chirps);
  EXPECT_TRUE(r.truncated_chirp);
  EXPECT_EQ(r.warnings, cube->report.warnings);
  ASSERT_EQ(r.warnings.size(), 1u);
}

TEST(Streaming, FramedRecordsFromFilesAndACorruptByteCount) {
  const auto& d = sphere_dataset();
  const auto bytes = slurp(d.dir / "capture.bin");
  const auto put = [](std::vector<std::byte>& out, std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) out.push_back(static_cast<std::byte>((v >> (8 * i)) & 0xff));
  };
  std::vector<std::byte> framed;
  std::size_t corrupt_at = 0;
  std::vector<std::byte> corrupt;
  std::uint32_t seq = 1;
  for (std::size_t at = 0; at < bytes.size(); at += 1456, ++seq) {
    const std::size_t len = std::min<std::size_t>(1456, bytes.size() - at);
    for (auto* out : {&framed, &corrupt}) {
      if (out == &corrupt && seq == 100) corrupt_at = corrupt.size();
      put(*out, seq, 4);
      put(*out, len, 4);
      // A byte_count of 64 GiB in record 100 of the corrupt copy.
      put(*out, out == &corrupt && seq == 100 ? (std::uint64_t{1} << 36) : at, 6);
      out->insert(out->end(), bytes.begin() + static_cast<std::ptrdiff_t>(at),
                  bytes.begin() + static_cast<std::ptrdiff_t>(at + len));
    }
  }
  const fs::path dir = fresh_dir("framed");
  write(dir / "framed_Raw_0.bin", std::span(framed).first(framed.size() / 2 + 5));
  write(dir / "framed_Raw_1.bin", std::span(framed).subspan(framed.size() / 2 + 5));
  write(dir / "corrupt.bin", corrupt);

  test::file_request req;
  req.cfg = d.dir / "radar.cfg";
  req.capture = d.dir / "capture.bin";
  auto plain = test::analyze_files(req);
  ASSERT_TRUE(plain) << plain.error().text();
  req.capture = dir / "framed_Raw_0.bin";
  auto a = test::analyze_files(req);
  ASSERT_TRUE(a) << a.error().text();
  EXPECT_TRUE(a->capture.report.framed_records);
  EXPECT_EQ(a->capture.report.packets, seq - 1);
  EXPECT_EQ(a->target.range_m, plain->target.range_m);
  EXPECT_EQ(a->target.snr_linear, plain->target.snr_linear);

  req.capture = dir / "corrupt.bin";
  auto bad = test::analyze_files(req);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().kind, error_kind::invalid_capture);
  EXPECT_NE(bad.error().message.find("byte offset " + std::to_string(corrupt_at)), std::string::npos)
      << bad.error().message;
  EXPECT_NE(bad.error().message.find("bounded"), std::string::npos) << bad.error().message;
}

TEST(FrameAnalyzer, FramesGiveWhatAnalyzeGivesForACaptureOfThoseFrames) {
  const auto& d = sphere_dataset();
  const auto bytes = slurp(d.dir / "capture.bin");
  const std::size_t bpf = d.cfg.derived.bytes_per_frame;
  auto bg = read_capture(d.dir / "background.bin");
  ASSERT_TRUE(bg);
  auto sphere = read_capture(d.dir / "calibration" / "sphere.bin");
  ASSERT_TRUE(sphere);
  auto cal = calibrate(d.cfg, *sphere, &*bg, {}, 0.063);
  ASSERT_TRUE(cal) << cal.error().text();
  analyze_options o;
  o.background = &*bg;
  o.calibration = *cal;
  o.geometry = dsp::geometry_hint{};
  o.geometry->shape = dsp::shape_kind::sphere;
  o.geometry->radius_m = 0.0315;
  o.maps = true;
  auto fa = frame_analyzer::create(d.cfg, o);
  ASSERT_TRUE(fa) << fa.error().text();

  for (std::size_t n : {std::size_t{1}, std::size_t{3}, bytes.size() / bpf}) {
    SCOPED_TRACE(n);
    std::vector<std::span<const std::byte>> frames;
    for (std::size_t f = 0; f < n; ++f) frames.push_back(std::span(bytes).subspan(f * bpf, bpf));
    auto live = fa->analyze(frames, "live");
    ASSERT_TRUE(live) << live.error().text();
    const capture_data file = in_memory(std::vector<std::byte>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n * bpf)), "live");
    auto whole = analyze(d.cfg, file, o);
    ASSERT_TRUE(whole) << whole.error().text();
    EXPECT_EQ(analysis_to_json(*live), analysis_to_json(*whole));
    ASSERT_TRUE(live->maps && whole->maps);
    EXPECT_EQ(live->maps->rd.values, whole->maps->rd.values);
    EXPECT_EQ(live->maps->ra.values, whole->maps->ra.values);
    EXPECT_EQ(live->maps->frame, static_cast<int>(n) - 1);
    EXPECT_TRUE(live->em.flags.calibrated);
  }

  // A background recorded from live frames equals the one built from the background capture.
  const auto bg_bytes = slurp(d.dir / "background.bin");
  std::vector<std::span<const std::byte>> bg_frames;
  for (std::size_t f = 0; f + bpf <= bg_bytes.size(); f += bpf) bg_frames.push_back(std::span(bg_bytes).subspan(f, bpf));
  auto model = build_background(d.cfg, bg_frames, o.measure);
  ASSERT_TRUE(model) << model.error().text();
  analyze_options no_bg = o;
  no_bg.background = nullptr;
  auto fb = frame_analyzer::create(d.cfg, no_bg);
  ASSERT_TRUE(fb);
  ASSERT_TRUE(fb->set_background(std::move(*model)));
  std::vector<std::span<const std::byte>> frames;
  for (std::size_t f = 0; f < 3; ++f) frames.push_back(std::span(bytes).subspan(f * bpf, bpf));
  auto with_live_bg = fb->analyze(frames, "live");
  auto with_file_bg = fa->analyze(frames, "live");
  ASSERT_TRUE(with_live_bg && with_file_bg);
  json a = analysis_to_json(*with_live_bg), b = analysis_to_json(*with_file_bg);
  a["capture"].erase("background");
  b["capture"].erase("background");
  EXPECT_EQ(a, b);
  EXPECT_TRUE(with_live_bg->target.background_subtracted);

  // Errors: no frames; a frame of the wrong size.
  auto none = fa->analyze({}, "live");
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().kind, error_kind::invalid_argument);
  frames[1] = frames[1].first(bpf - 4);
  auto wrong = fa->analyze(frames, "live");
  ASSERT_FALSE(wrong);
  EXPECT_EQ(wrong.error().kind, error_kind::invalid_capture);
}

TEST(Streaming, CalibrateFromFilesEqualsFromMemory) {
  const auto& d = sphere_dataset();
  auto sphere = read_capture(d.dir / "calibration" / "sphere.bin");
  auto bg = read_capture(d.dir / "background.bin");
  ASSERT_TRUE(sphere && bg);
  EXPECT_TRUE(sphere->from_files);
  EXPECT_TRUE(sphere->bytes.empty());
  auto files = calibrate(d.cfg, *sphere, &*bg, {}, 0.063);
  const capture_data sm = in_memory(slurp(d.dir / "calibration" / "sphere.bin"), sphere->name);
  const capture_data bm = in_memory(slurp(d.dir / "background.bin"), bg->name);
  auto mem = calibrate(d.cfg, sm, &bm, {}, 0.063);
  ASSERT_TRUE(files && mem);
  json a = calibration_to_json(*files), b = calibration_to_json(*mem);
  a.erase("created_utc");
  b.erase("created_utc");
  EXPECT_EQ(a, b);
}

TEST(Streaming, AllZeroCaptureIsRefusedNotMeasuredEvenWithABackground) {
  const auto& d = sphere_dataset();
  const std::size_t bpf = d.cfg.derived.bytes_per_frame;
  const auto background = slurp(d.dir / "background.bin");
  capture_data zeros = in_memory(std::vector<std::byte>(4 * bpf, std::byte{0}), "zeros.bin");
  capture_data bg = in_memory(background, "background.bin");
  for (const bool with_background : {true, false}) {
    analyze_options o;
    o.background = with_background ? &bg : nullptr;
    auto a = analyze(d.cfg, zeros, o);
    ASSERT_FALSE(a) << "an all-zero capture was measured (with_background " << with_background << ")";
    if (with_background) {
      // Before the gate this gave a metal-like σ (the negated clutter): now a clear refusal.
      EXPECT_EQ(a.error().kind, error_kind::invalid_capture);
      EXPECT_NE(a.error().message.find("every sample of its 4 frames is 0"), std::string::npos) << a.error().text();
    } else {
      EXPECT_TRUE(a.error().kind == error_kind::invalid_capture || a.error().kind == error_kind::no_target) << a.error().text();
    }
  }
  // The same for a reference capture of zeros.
  capture_data scene = in_memory(slurp(d.dir / "capture.bin"), "capture.bin");
  analyze_options o;
  o.background = &bg;
  o.reference = &zeros;
  auto a = analyze(d.cfg, scene, o);
  ASSERT_FALSE(a);
  EXPECT_NE(a.error().message.find("reference"), std::string::npos) << a.error().text();
}

TEST(Streaming, BrokenRawSetPartsAreErrorsNotAShorterCapture) {
  const auto& d = sphere_dataset();
  const auto bytes = slurp(d.dir / "capture.bin");
  const std::size_t half = bytes.size() / 2;
  auto make_set = [&](const std::string& tag) {
    const fs::path dir = fresh_dir(tag);
    write(dir / "s_Raw_0.bin", std::span(bytes).first(half));
    return dir;
  };
  struct scenario {
    std::string tag, says;
    std::function<void(const fs::path&)> break_it;
  };
  const std::vector<scenario> cases = {
      {"gap", "has a gap: s_Raw_2.bin exists but s_Raw_1.bin does not",
       [&](const fs::path& dir) { write(dir / "s_Raw_2.bin", std::span(bytes).subspan(half)); }},
      {"empty", "is empty (0 bytes)", [&](const fs::path& dir) { std::ofstream(dir / "s_Raw_1.bin"); }},
      {"dangling", "a broken link", [&](const fs::path& dir) { fs::create_symlink(dir / "nowhere.bin", dir / "s_Raw_1.bin"); }},
      {"loop", "cannot read", [&](const fs::path& dir) { fs::create_symlink(dir / "s_Raw_1.bin", dir / "s_Raw_1.bin"); }},
  };
  for (const auto& c : cases) {
    const fs::path dir = make_set(c.tag);
    c.break_it(dir);
    auto cap = read_capture(dir / "s_Raw_0.bin");
    ASSERT_FALSE(cap) << c.tag << ": the broken set was read as a capture";
    EXPECT_NE(cap.error().message.find(c.says), std::string::npos) << c.tag << ": " << cap.error().text();
  }
  // A whole set still reads.
  const fs::path ok = make_set("whole");
  write(ok / "s_Raw_1.bin", std::span(bytes).subspan(half));
  auto cap = read_capture(ok / "s_Raw_0.bin");
  ASSERT_TRUE(cap) << cap.error().text();
  EXPECT_EQ(cap->files.size(), 2u);
}
