// End to end on simulated captures (every layout) and on the real captures: the accuracy targets
// of the DSP issue — range within 1 cm, angle within 1°, RCS within 1 dB of the simulator's truth,
// ε within 15 % on thick dielectrics with geometry hints at 0.4–1.8 m.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include <unistd.h>

#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/sim/scene_json.hpp"
#include "pipeline_helpers.hpp"

namespace fs = std::filesystem;
using namespace llmaterial;
using namespace llmaterial::pipeline;
using namespace llmaterial::sim;
using llmaterial::test::file_request;
using llmaterial::test::analyze_files;
using llmaterial::test::calibrate_files;
using nlohmann::json;

namespace {

fs::path fresh_dir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("llmaterial-it-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

struct layout_case {
  const char* name;
  dsp::lane_layout lanes;
  dsp::iq_order iq;
};

// Simulates a preset per object, calibrates with the sphere and analyses every object.
struct dataset_run {
  fs::path dir;
  dataset_summary summary;
  dsp::calibration cal;
  std::map<std::string, analysis> results;
};

dataset_run run_preset(const std::string& preset, const layout_case& lc) {
  dataset_run run;
  run.dir = fresh_dir(preset + "-" + lc.name);
  auto spec = preset_scene(preset);
  EXPECT_TRUE(spec) << spec.error();
  write_options w;
  w.lanes = lc.lanes;
  w.iq = lc.iq;
  auto ds = write_object_dataset(*spec, run.dir, w);
  EXPECT_TRUE(ds) << ds.error();
  run.summary = *ds;

  file_request cal_req;
  cal_req.capture = run.dir / "calibration" / "sphere.bin";
  cal_req.cfg = run.dir / "radar.cfg";
  cal_req.background = run.dir / "background.bin";
  if (lc.lanes == dsp::lane_layout::delaned) cal_req.measure.layout.lanes = dsp::lane_layout::delaned;
  auto cal = calibrate_files(cal_req, 0.063);
  EXPECT_TRUE(cal) << cal.error().text();
  run.cal = *cal;
  const fs::path cal_path = run.dir / "calibration.json";
  EXPECT_TRUE(write_calibration(*cal, cal_path));

  for (const auto& c : ds->captures) {
    file_request req = cal_req;
    req.capture = run.dir / c.capture;
    req.calibration = cal_path;
    auto g = geometry_from_text_or_file((run.dir / c.geometry).string());
    EXPECT_TRUE(g) << g.error();
    req.geometry = *g;
    auto a = analyze_files(req);
    EXPECT_TRUE(a) << c.name << ": " << a.error().text();
    if (a) run.results.emplace(c.name, std::move(*a));
  }
  return run;
}

double truth_of(const dataset_run& run, const std::string& name, const char* key) {
  for (const auto& c : run.summary.captures)
    if (c.name == name) return c.truth.at(key).get<double>();
  ADD_FAILURE() << "no truth for " << name;
  return 0;
}

}  // namespace

class ThickDielectrics : public ::testing::TestWithParam<layout_case> {};

TEST_P(ThickDielectrics, MeetsAccuracyTargets) {
  const auto run = run_preset("thick", GetParam());
  ASSERT_EQ(run.results.size(), run.summary.captures.size());
  for (const auto& [name, a] : run.results) {
    SCOPED_TRACE(name);
    const json aj = analysis_to_json(a);
    const json& p = aj.at("parameters");
    EXPECT_NEAR(p.at("range_m").get<double>(), truth_of(run, name, "range_m"), 0.01);
    EXPECT_NEAR(p.at("angle_deg").get<double>(), truth_of(run, name, "angle_deg"), 1.0);
    ASSERT_TRUE(p.at("rcs_m2").is_number());
    const double rcs_db = 10 * std::log10(p.at("rcs_m2").get<double>() / truth_of(run, name, "rcs_m2"));
    EXPECT_LT(std::fabs(rcs_db), 1.0) << "RCS off by " << rcs_db << " dB";
    ASSERT_TRUE(p.at("relative_permittivity").is_number()) << aj.dump(2);
    const double eps = p.at("relative_permittivity").get<double>();
    const double eps_true = truth_of(run, name, "relative_permittivity");
    EXPECT_NEAR(eps / eps_true, 1.0, 0.15) << "eps " << eps << " truth " << eps_true;
    EXPECT_EQ(aj.at("flags").at("normalization"), "geometry");
    EXPECT_FALSE(aj.at("flags").at("conductor_like").get<bool>());
    // The 68 % interval must be an interval around the value.
    const json& iv = aj.at("uncertainty").at("relative_permittivity");
    EXPECT_LE(iv.at(0).get<double>(), eps);
    if (iv.at(1).is_number()) {
      EXPECT_GE(iv.at(1).get<double>(), eps);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Layouts, ThickDielectrics,
                         ::testing::Values(layout_case{"raw_qfirst", dsp::lane_layout::raw, dsp::iq_order::q_first},
                                           layout_case{"raw_ifirst", dsp::lane_layout::raw, dsp::iq_order::i_first},
                                           layout_case{"delaned_qfirst", dsp::lane_layout::delaned, dsp::iq_order::q_first},
                                           layout_case{"delaned_ifirst", dsp::lane_layout::delaned, dsp::iq_order::i_first}),
                         [](const auto& info) { return std::string(info.param.name); });

// Flat plates facing the radar on boresight (the colleague's bug report): in its near field a
// plate's measured azimuth swings by up to ±0.9° with range (the array's pairs see different
// Fresnel-zone edges), and placing the plate on that azimuth moved it 5 mm sideways, where the
// array-averaged σ_PEC is 1.4 dB lower: Γ_f 0.675 [0.636, 0.717] for a true 0.578 (ε 26.6 for 14).
// The azimuth fits several lateral positions whose σ_PEC differ by up to ~2 dB and the peak azimuth
// cannot tell them apart, so this is the uncertainty route: the truth must lie inside the 68 % Γ_f
// interval (it did not before: [0.636, 0.717] at 0.9 m, [0.473, 0.533] at 1.1 m for 0.578); ε within
// 15 % only where the azimuth ray is already right (docs/physics.md §7).
struct plate_case {
  const char* name;
  double width_m, height_m, range_m, eps;
  bool eps_within_15_percent;
};

class BoresightPlates : public ::testing::TestWithParam<plate_case> {};

TEST_P(BoresightPlates, TruthInsideTheIntervalAndEpsAccurate) {
  const plate_case& pc = GetParam();
  const fs::path dir = fresh_dir(std::string("plate-") + pc.name);
  json scene = {{"name", pc.name}, {"frames", 8}, {"seed", 11}, {"noise_std_counts", 2.0},
                {"objects", json::array({{{"name", pc.name}, {"material", {{"eps", {pc.eps, -0.01}}}},
                                          {"category", "ceramic"},
                                          {"shape", {{"shape", "plate"}, {"width_m", pc.width_m}, {"height_m", pc.height_m}}},
                                          {"range_m", pc.range_m}, {"angle_deg", 0}}})}};
  auto spec = scene_from_json(scene);
  ASSERT_TRUE(spec) << spec.error();
  auto ds = write_dataset(*spec, dir);
  ASSERT_TRUE(ds) << ds.error();
  file_request cal_req;
  cal_req.capture = dir / "calibration" / "sphere.bin";
  cal_req.cfg = dir / "radar.cfg";
  cal_req.background = dir / "background.bin";
  auto cal = calibrate_files(cal_req, 0.063);
  ASSERT_TRUE(cal) << cal.error().text();
  ASSERT_TRUE(write_calibration(*cal, dir / "cal.json"));
  file_request req = cal_req;
  req.capture = dir / "capture.bin";
  req.calibration = dir / "cal.json";
  auto g = geometry_from_text_or_file((dir / "geometry.json").string());
  ASSERT_TRUE(g) << g.error();
  req.geometry = *g;
  auto a = analyze_files(req);
  ASSERT_TRUE(a) << a.error().text();
  const json aj = analysis_to_json(*a);
  const json truth = json::parse(std::ifstream(dir / "truth.json"));
  const json& p = aj.at("parameters");
  const double gamma_true = truth.at("fresnel_coefficient").get<double>();
  const json& iv = aj.at("uncertainty").at("fresnel_coefficient");
  EXPECT_LE(iv.at(0).get<double>(), gamma_true) << aj.dump(2);
  EXPECT_GE(iv.at(1).get<double>(), gamma_true) << aj.dump(2);
  if (pc.eps_within_15_percent) {
    ASSERT_TRUE(p.at("relative_permittivity").is_number());
    const double eps_true = truth.at("apparent_permittivity").get<double>();
    EXPECT_NEAR(p.at("relative_permittivity").get<double>() / eps_true, 1.0, 0.15);
    const double pec_db = 10 * std::log10(aj.at("capture").at("sigma_pec_m2").get<double>() /
                                          truth.at("sigma_pec_m2").get<double>());
    EXPECT_LT(std::fabs(pec_db), 0.5) << "σ_PEC off by " << pec_db << " dB";
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(BugReport, BoresightPlates,
                         ::testing::Values(plate_case{"p14a_15x10_0m90", 0.15, 0.10, 0.90, 14.0, false},
                                           plate_case{"p4_15x10_0m90", 0.15, 0.10, 0.90, 4.1, false},
                                           plate_case{"p14b_10x10_1m00", 0.10, 0.10, 1.00, 14.0, true},
                                           plate_case{"p14c_15x10_0m70", 0.15, 0.10, 0.70, 14.0, true},
                                           plate_case{"p14_15x10_1m10", 0.15, 0.10, 1.10, 14.0, false}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(PaperPreset, MetalsAreConductorLikeAndGeometryHolds) {
  const auto run = run_preset("paper", {"raw_qfirst", dsp::lane_layout::raw, dsp::iq_order::q_first});
  ASSERT_EQ(run.results.size(), 7u);
  for (const auto& [name, a] : run.results) {
    SCOPED_TRACE(name);
    const json aj = analysis_to_json(a);
    const json& p = aj.at("parameters");
    EXPECT_NEAR(p.at("range_m").get<double>(), truth_of(run, name, "range_m"), 0.01);
    EXPECT_NEAR(p.at("angle_deg").get<double>(), truth_of(run, name, "angle_deg"), 1.0);
    const double rcs_db = 10 * std::log10(p.at("rcs_m2").get<double>() / truth_of(run, name, "rcs_m2"));
    EXPECT_LT(std::fabs(rcs_db), 1.0) << "RCS off by " << rcs_db << " dB";
    const bool metal = name.rfind("metal", 0) == 0;
    EXPECT_EQ(aj.at("flags").at("conductor_like").get<bool>(), metal);
    EXPECT_EQ(p.at("relative_permittivity").is_null(), metal);
  }
}

TEST(RealCaptures, MmrobotPeakAtOnePointEightSix) {
  const fs::path real = fs::path(LLMATERIAL_SHARED_DIR) / "data" / "real";
  if (!fs::exists(real / "mmrobot_iwr1443_static_50frames.bin")) GTEST_SKIP() << "no real captures in " << real;
  file_request req;
  req.capture = real / "mmrobot_iwr1443_static_50frames.bin";
  req.cfg = real / "mmrobot_iwr1443.cfg";
  req.measure.layout.auto_detect = true;
  auto a = analyze_files(req);
  ASSERT_TRUE(a) << a.error().text();
  const json aj = analysis_to_json(*a);
  // README: strongest return at range bin 19 = 1.86 m (0.0976 m per bin).
  EXPECT_NEAR(aj["parameters"]["range_m"].get<double>(), 1.86, 0.05);
  EXPECT_EQ(aj["capture"]["layout"]["name"], "raw/i-first/2-lane/interleaved");
  EXPECT_TRUE(aj["capture"]["layout_detection"]["confident"].get<bool>());
  EXPECT_EQ(aj["capture"]["frames"], 50);
  EXPECT_FALSE(aj["flags"]["calibrated"].get<bool>());
  EXPECT_TRUE(aj["parameters"]["rcs_m2"].is_null());
}

TEST(RealCaptures, Awr16xxTruncatedTailIsReported) {
  const fs::path real = fs::path(LLMATERIAL_SHARED_DIR) / "data" / "real";
  if (!fs::exists(real / "uw_awr16xx_static_8frames.bin")) GTEST_SKIP() << "no real captures in " << real;
  file_request req;
  req.capture = real / "uw_awr16xx_static_8frames.bin";
  req.cfg = real / "uw_awr16xx.cfg";
  req.measure.window.min_range_m = 0.5;  // bin 29 lies at 29 × 0.117 m with the placeholder profile
  auto a = analyze_files(req);
  ASSERT_TRUE(a) << a.error().text();
  const json aj = analysis_to_json(*a);
  EXPECT_EQ(aj["capture"]["frames"], 7);
  EXPECT_GT(aj["capture"]["dropped_bytes"].get<std::size_t>(), 0u);
  EXPECT_TRUE(aj["capture"]["truncated_chirp"].get<bool>());
  ASSERT_FALSE(aj["capture"]["warnings"].empty());
}

TEST(Maps, WritesPngNpyCsv) {
  const auto dir = fresh_dir("maps");
  auto spec = preset_scene("calibration");
  ASSERT_TRUE(spec);
  auto ds = write_dataset(*spec, dir);
  ASSERT_TRUE(ds) << ds.error();
  file_request req;
  req.capture = dir / "capture.bin";
  req.cfg = dir / "radar.cfg";
  req.background = dir / "background.bin";
  req.maps_dir = dir / "maps";
  auto a = analyze_files(req);
  ASSERT_TRUE(a) << a.error().text();
  for (const char* f : {"rd_map.png", "rd_map.npy", "rd_map.csv", "ra_map.png", "ra_map.npy", "ra_map.csv"}) {
    ASSERT_TRUE(fs::exists(dir / "maps" / f)) << f;
    EXPECT_GT(fs::file_size(dir / "maps" / f), 100u) << f;
  }
  // PNG signature and an .npy header with the RD map's shape (256 range bins × 32 Doppler bins).
  std::ifstream png(dir / "maps" / "rd_map.png", std::ios::binary);
  char sig[8];
  png.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  std::ifstream npy(dir / "maps" / "rd_map.npy", std::ios::binary);
  std::string head(128, '\0');
  npy.read(head.data(), 128);
  EXPECT_NE(head.find("(256, 32)"), std::string::npos) << head;
}

TEST(Layouts, InterleavedAndFourLaneCapturesMeasureTheSame) {
  // The simulator writes per-RX blocks; re-encode the same samples channel-interleaved on 2 and on
  // 4 lanes (xWR14xx styles, cfg adcbufCfg ChanInterleave = 0) and check the pipeline measures
  // identical parameters, with a calibration recorded in the block layout (the fingerprint
  // excludes the byte layout, conventions.md §6).
  const auto dir = fresh_dir("interleaved");
  auto spec = preset_scene("thick");
  ASSERT_TRUE(spec);
  spec->scene.objects.resize(1);  // the glass block
  auto ds = write_object_dataset(*spec, dir);
  ASSERT_TRUE(ds) << ds.error();
  file_request cal_req;
  cal_req.capture = dir / "calibration" / "sphere.bin";
  cal_req.cfg = dir / "radar.cfg";
  cal_req.background = dir / "background.bin";
  auto cal = calibrate_files(cal_req, 0.063);
  ASSERT_TRUE(cal) << cal.error().text();
  ASSERT_TRUE(write_calibration(*cal, dir / "cal.json"));

  auto cfg = read_config(dir / "radar.cfg");
  ASSERT_TRUE(cfg);
  std::string text = *read_text_file(dir / "radar.cfg");
  const auto pos = text.find("adcbufCfg -1 0 1 1 1");
  ASSERT_NE(pos, std::string::npos) << text;
  text.replace(pos, 20, "adcbufCfg -1 0 1 0 1");
  std::ofstream(dir / "interleaved.cfg") << text;
  auto icfg = read_config(dir / "interleaved.cfg");
  ASSERT_TRUE(icfg) << icfg.error().text();

  file_request base = cal_req;
  base.capture = dir / ds->captures[0].capture;
  base.calibration = dir / "cal.json";
  base.geometry = *geometry_from_text_or_file((dir / ds->captures[0].geometry).string());
  auto ref = analyze_files(base);
  ASSERT_TRUE(ref) << ref.error().text();
  const json refj = analysis_to_json(*ref);

  for (int lanes : {2, 4}) {
    SCOPED_TRACE(lanes);
    dsp::capture_layout l = dsp::default_layout(*icfg);
    l.num_lanes = lanes;
    ASSERT_TRUE(l.interleaved);
    const std::string tag = std::to_string(lanes);
    for (const auto& [src, dst] : {std::pair{base.capture, dir / ("scene_il" + tag + ".bin")},
                                   std::pair{*base.background, dir / ("bg_il" + tag + ".bin")}}) {
      auto cap = read_capture(src);
      ASSERT_TRUE(cap) << cap.error().text();
      auto dec = decode(*cap, *cfg, {});
      ASSERT_TRUE(dec) << dec.error().text();
      const auto bytes = dsp::encode_capture(dec->cube, *icfg, l);
      ASSERT_EQ(bytes.size(), dec->cube.frames * icfg->derived.bytes_per_frame);
      ASSERT_TRUE(write_file_atomic(dst, bytes.data(), bytes.size()));
    }
    file_request req = base;
    req.cfg = dir / "interleaved.cfg";
    req.capture = dir / ("scene_il" + tag + ".bin");
    req.background = dir / ("bg_il" + tag + ".bin");
    req.measure.layout.num_lanes = lanes;
    auto a = analyze_files(req);
    ASSERT_TRUE(a) << a.error().text();
    const json aj = analysis_to_json(*a);
    EXPECT_TRUE(aj["capture"]["layout"]["interleaved"].get<bool>());
    for (const char* k : {"range_m", "angle_deg", "snr_db", "rcs_m2", "fresnel_coefficient", "relative_permittivity"}) {
      const double want = refj["parameters"][k].get<double>();
      EXPECT_NEAR(aj["parameters"][k].get<double>(), want, 1e-6 * std::max(1.0, std::fabs(want))) << k;
    }
    // And the self-check finds the interleaving on its own.
    file_request autodetect = req;
    autodetect.measure.layout = {};
    autodetect.measure.layout.auto_detect = true;
    auto b = analyze_files(autodetect);
    ASSERT_TRUE(b) << b.error().text();
    const json bj = analysis_to_json(*b);
    EXPECT_EQ(bj["capture"]["layout"]["num_lanes"], lanes);
    EXPECT_TRUE(bj["capture"]["layout"]["interleaved"].get<bool>());
  }
}

TEST(GeometryHint, ContainerKeysRoundTripIntoTheAnalysis) {
  // "hollow"/"solid" and "wall_thickness_m" are optional additions to conventions.md §4 for the
  // reasoners: they must survive parsing and reach the analysis JSON the reasoners read.
  auto g = geometry_from_json(nlohmann::json::parse(R"({"shape": "cylinder", "radius_m": 0.04, "height_m": 0.1,
                                                        "solid": false, "wall_thickness_m": 0.0025})"));
  ASSERT_TRUE(g) << g.error();
  ASSERT_TRUE(g->hollow);
  EXPECT_TRUE(*g->hollow);
  ASSERT_TRUE(g->wall_thickness_m);
  EXPECT_DOUBLE_EQ(*g->wall_thickness_m, 0.0025);
  const auto j = geometry_to_json(*g);
  EXPECT_EQ(j["hollow"], true);
  EXPECT_DOUBLE_EQ(j["wall_thickness_m"].get<double>(), 0.0025);
  EXPECT_FALSE(j.contains("solid"));
  // Without them the hint is exactly the four-key shape of conventions.md §4.
  auto plain = geometry_from_json(nlohmann::json::parse(R"({"shape": "sphere", "radius_m": 0.0315})"));
  ASSERT_TRUE(plain);
  EXPECT_EQ(geometry_to_json(*plain), nlohmann::json::parse(R"({"shape": "sphere", "radius_m": 0.0315})"));
}

TEST(CalibrationFile, ImpossibleOrWrongTypedFieldsAreRefusedNamingTheField) {
  const nlohmann::json good = {{"kind", "llmaterial.calibration"}, {"version", 1}, {"k_m2", 1.3e8}, {"k_rel_uncertainty", 0.005},
                               {"sphere_diameter_m", 0.063}, {"range_m", 1.0}, {"fingerprint", "45bd428897e9e348"},
                               {"processing", "range=hann"}, {"frames", 8}, {"snr_db", 56.0}, {"source", "sphere.bin"}};
  ASSERT_TRUE(llmaterial::pipeline::calibration_from_json(good, "cal.json"));
  const std::vector<std::pair<std::string, nlohmann::json>> bad = {
      {"k_m2", 1e308}, {"k_m2", -1.0}, {"k_rel_uncertainty", -0.1}, {"k_rel_uncertainty", 3.0}, {"sphere_diameter_m", -0.063},
      {"sphere_diameter_m", 0.0}, {"range_m", -1.0}, {"frames", "eight"}, {"frames", 2.5}, {"snr_db", "high"}, {"source", 5},
      {"angle_deg", nlohmann::json::array()}};
  for (const auto& [key, value] : bad) {
    nlohmann::json j = good;
    j[key] = value;
    auto c = llmaterial::pipeline::calibration_from_json(j, "cal.json");
    ASSERT_FALSE(c) << key << " = " << value.dump() << " was accepted";
    EXPECT_NE(c.error().find("calibration." + key), std::string::npos) << c.error();
    EXPECT_NE(c.error().find("cal.json"), std::string::npos) << c.error();
  }
}
