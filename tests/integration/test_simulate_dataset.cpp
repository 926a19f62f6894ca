#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <complex>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/sim/scene_json.hpp"

using namespace llmaterial;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

constexpr double pi = 3.14159265358979323846;

std::string read_text(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream os;
  os << f.rdbuf();
  return os.str();
}

std::vector<std::byte> read_bytes(const fs::path& p) {
  const std::string s = read_text(p);
  std::vector<std::byte> out(s.size());
  std::memcpy(out.data(), s.data(), s.size());
  return out;
}

json read_json(const fs::path& p) { return json::parse(read_text(p)); }

// A scratch directory removed at the end of the test.
struct temp_dir {
  fs::path path;
  temp_dir() {
    std::random_device rd;
    path = fs::temp_directory_path() / ("llmaterial_sim_test_" + std::to_string(rd()) + std::to_string(rd()));
    fs::create_directories(path);
  }
  ~temp_dir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

// Range (m) of the strongest background-subtracted return of channel 0, frame 0, loop 0.
double strongest_range(const dsp::radar_cube& cube, const dsp::radar_cube& background, const dsp::radar_config& cfg) {
  const int n = cube.samples;
  double best = 0, best_k = 0;
  for (double k = 2; k < n / 2; k += 0.05) {
    std::complex<double> acc = 0;
    for (int i = 0; i < n; ++i)
      acc += std::complex<double>(cube.at(0, 0, 0, i) - background.at(0, 0, 0, i)) * std::polar(1.0, -2 * pi * k * i / n);
    if (std::norm(acc) > best) best = std::norm(acc), best_k = k;
  }
  return best_k * cfg.derived.range_bin_m;
}

}  // namespace

TEST(SimulateDataset, PaperConfigTextMatchesTheShippedFile) {
  EXPECT_EQ(read_text(fs::path(LLMATERIAL_SOURCE_DIR) / "config" / "iwr6843isk_paper.cfg"), std::string(sim::paper_config_text()));
}

TEST(SimulateDataset, PaperPresetWritesEveryFile) {
  temp_dir tmp;
  auto spec = sim::preset_scene("paper");
  ASSERT_TRUE(spec) << spec.error();
  ASSERT_EQ(spec->scene.objects.size(), 7u);
  const auto t0 = std::chrono::steady_clock::now();
  auto summary = sim::write_object_dataset(*spec, tmp.path);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(summary) << summary.error();
  RecordProperty("paper_dataset_s", std::to_string(secs));
  EXPECT_TRUE(summary->warnings.empty()) << summary->warnings.front();

  const fs::path d = tmp.path;
  for (const char* f : {"radar.cfg", "background.bin", "calibration/sphere.bin", "calibration/truth.json", "dataset.json", "scene.json"})
    EXPECT_TRUE(fs::exists(d / f)) << f;

  auto cfg = dsp::parse_radar_config(read_text(d / "radar.cfg"), "radar.cfg");
  ASSERT_TRUE(cfg) << cfg.error().message;
  EXPECT_TRUE(cfg->q_first);  // the paper cfg's SampleSwap = 1 is kept by default
  const std::size_t expected_bytes = cfg->derived.bytes_per_frame * 8;
  EXPECT_EQ(fs::file_size(d / "background.bin"), expected_bytes);
  EXPECT_EQ(fs::file_size(d / "calibration/sphere.bin"), expected_bytes);

  const json manifest = read_json(d / "dataset.json");
  EXPECT_EQ(manifest["kind"], "llmaterial.dataset");
  EXPECT_EQ(manifest["frames"], 8);
  EXPECT_EQ(manifest["bytes_per_frame"], cfg->derived.bytes_per_frame);
  EXPECT_EQ(manifest["layout"]["lanes"], "raw");
  EXPECT_EQ(manifest["layout"]["iq"], "q-first");
  EXPECT_EQ(manifest["background"], "background.bin");
  EXPECT_EQ(manifest["calibration"]["capture"], "calibration/sphere.bin");
  EXPECT_NEAR(manifest["calibration"]["range_m"].get<double>(), 1.0, 1e-9);
  ASSERT_EQ(manifest["captures"].size(), 7u);

  const auto layout = [&] {
    dsp::capture_layout l = dsp::default_layout(*cfg);
    return l;
  }();
  auto bg = dsp::decode_capture(read_bytes(d / "background.bin"), *cfg, layout);
  ASSERT_TRUE(bg) << bg.error().message;
  const std::vector<std::string> names{"metal_bottle", "metal_box", "glass_bottle", "glass_cup",
                                       "ceramic_cup", "ceramic_mug", "plastic_bottle"};
  for (std::size_t i = 0; i < names.size(); ++i) {
    const auto& c = manifest["captures"][i];
    EXPECT_EQ(c["name"], names[i]);
    for (const char* key : {"capture", "geometry", "truth_file"}) EXPECT_TRUE(fs::exists(d / c[key].get<std::string>())) << key;
    EXPECT_EQ(fs::file_size(d / c["capture"].get<std::string>()), expected_bytes) << names[i];
    EXPECT_EQ(c["layout"]["iq"], "q-first");
    const json truth = read_json(d / c["truth_file"].get<std::string>());
    EXPECT_EQ(truth["name"], names[i]);
    EXPECT_EQ(truth["category"], c["category"]);
    for (const char* key : {"range_m", "angle_deg", "velocity_mps", "rcs_m2", "sigma_pec_m2", "fresnel_coefficient",
                            "relative_permittivity", "apparent_permittivity", "reflection_coefficient", "geometry"})
      EXPECT_TRUE(truth.contains(key)) << names[i] << " " << key;
    // The hint is the true outer shape, plus "hollow" for the thin-walled containers (what a camera
    // would add); it never gives the wall's thickness or material away.
    json hint = read_json(d / c["geometry"].get<std::string>());
    const bool walled = names[i] != "metal_bottle" && names[i] != "metal_box";
    EXPECT_EQ(hint.value("hollow", false), walled) << names[i];
    EXPECT_FALSE(hint.contains("wall_thickness_m")) << names[i];
    hint.erase("hollow");
    EXPECT_EQ(hint, truth["geometry"]);
    // The capture decodes in the announced layout and the object is where the truth says.
    auto cap = dsp::decode_capture(read_bytes(d / c["capture"].get<std::string>()), *cfg, layout);
    ASSERT_TRUE(cap) << cap.error().message;
    EXPECT_EQ(cap->report.frames, 8u);
    EXPECT_EQ(cap->report.clipped_samples, 0u);
    EXPECT_NEAR(strongest_range(cap->cube, bg->cube, *cfg), truth["range_m"].get<double>(), 0.06) << names[i];
  }
  const json m0 = manifest["captures"][0]["truth"];
  EXPECT_EQ(m0["category"], "metal");
  EXPECT_TRUE(m0["relative_permittivity"].is_null());
  EXPECT_NEAR(m0["fresnel_coefficient"].get<double>(), 1.0, 1e-9);
  const json cal = read_json(d / "calibration/truth.json");
  EXPECT_NEAR(cal["sphere_diameter_m"].get<double>(), 0.063, 1e-12);
  EXPECT_NEAR(cal["rcs_m2"].get<double>(), 0.0029, 0.0002);
}

TEST(SimulateDataset, IqOrderAndLanesAreWriteOptions) {
  temp_dir tmp;
  auto spec = sim::preset_scene("calibration");
  ASSERT_TRUE(spec) << spec.error();
  spec->scene.frames = 2;
  sim::write_options opt;
  opt.iq = dsp::iq_order::i_first;
  opt.lanes = dsp::lane_layout::delaned;
  opt.calibration = false;
  auto summary = sim::write_dataset(*spec, tmp.path, opt);
  ASSERT_TRUE(summary) << summary.error();
  const std::string text = read_text(tmp.path / "radar.cfg");
  EXPECT_NE(text.find("adcbufCfg -1 0 0 1 1"), std::string::npos);  // SampleSwap 0 = I first
  auto cfg = dsp::parse_radar_config(text, "radar.cfg");
  ASSERT_TRUE(cfg);
  EXPECT_FALSE(cfg->q_first);
  const json manifest = read_json(tmp.path / "dataset.json");
  EXPECT_EQ(manifest["layout"]["lanes"], "delaned");
  EXPECT_EQ(manifest["layout"]["iq"], "i-first");
  EXPECT_TRUE(manifest["calibration"].is_null());
  EXPECT_FALSE(fs::exists(tmp.path / "calibration"));
  for (const char* f : {"capture.bin", "background.bin", "truth.json", "geometry.json"}) EXPECT_TRUE(fs::exists(tmp.path / f)) << f;

  dsp::capture_layout right = dsp::default_layout(*cfg);
  right.lanes = dsp::lane_layout::delaned;
  auto cap = dsp::decode_capture(read_bytes(tmp.path / "capture.bin"), *cfg, right);
  auto bg = dsp::decode_capture(read_bytes(tmp.path / "background.bin"), *cfg, right);
  ASSERT_TRUE(cap && bg);
  EXPECT_NEAR(strongest_range(cap->cube, bg->cube, *cfg), 1.0, 0.05);
  const json truth = read_json(tmp.path / "truth.json");
  EXPECT_EQ(truth["name"], "calibration_sphere");
  EXPECT_EQ(truth["capture"], "capture.bin");
  ASSERT_EQ(truth["objects"].size(), 1u);
  // Expected 30 counts per sample from the default gain: the decoded cube says so too.
  double amp = 0;
  for (int n = 0; n < cap->cube.samples; ++n) amp += std::abs(cap->cube.at(0, 0, 0, n) - bg->cube.at(0, 0, 0, n));
  EXPECT_NEAR(amp / cap->cube.samples, truth["expected_amplitude_counts"].get<double>(), 2.5);
}

TEST(SimulateDataset, SceneFileWithRelativeCfgAndCustomMaterial) {
  temp_dir tmp;
  std::string cfg_text(sim::paper_config_text());
  cfg_text.replace(cfg_text.find("frameCfg 0 2 32 0 100 1 0"), 25, "frameCfg 0 2 16 0 50 1 0");
  std::ofstream(tmp.path / "short.cfg") << cfg_text;
  const json scene = json::parse(R"({
    "name": "custom",
    "radar": {"cfg": "short.cfg"},
    "frames": 3, "seed": 11, "noise_std_counts": 1.0,
    "objects": [{"name": "jar", "material": {"eps": [4.0, -0.1], "name": "mystery", "category": "ceramic"},
                 "shape": {"shape": "cylinder", "radius_m": 0.04, "height_m": 0.12},
                 "range_m": 0.75, "angle_deg": -10, "wall": {"thickness_m": 0.004, "fill": "water"}}],
    "clutter": [{"range_m": 2.5, "angle_deg": 20, "rcs_m2": 0.2}]
  })");
  std::ofstream(tmp.path / "scene.json") << scene.dump(2);
  auto spec = sim::scene_from_file(tmp.path / "scene.json");
  ASSERT_TRUE(spec) << spec.error();
  EXPECT_EQ(spec->scene.objects[0].mat.model, dsp::material_model::layered);
  EXPECT_TRUE(spec->scene.objects[0].mat.backing.debye_water);
  auto summary = sim::write_dataset(*spec, tmp.path / "out");
  ASSERT_TRUE(summary) << summary.error();
  auto cfg = dsp::parse_radar_config(read_text(tmp.path / "out" / "radar.cfg"), "radar.cfg");
  ASSERT_TRUE(cfg);
  EXPECT_EQ(cfg->derived.num_loops, 16);
  EXPECT_EQ(fs::file_size(tmp.path / "out" / "capture.bin"), 3 * cfg->derived.bytes_per_frame);
  const json truth = read_json(tmp.path / "out" / "truth.json");
  EXPECT_EQ(truth["material"], "mystery");
  EXPECT_EQ(truth["category"], "ceramic");
  EXPECT_NEAR(truth["relative_permittivity"].get<double>(), 4.0, 1e-12);
  EXPECT_NEAR(truth["range_m"].get<double>(), 0.75, 1e-9);
  EXPECT_NEAR(truth["angle_deg"].get<double>(), -10.0, 1e-9);
  EXPECT_EQ(truth["object"]["wall"]["fill"], "water");
  // scene.json written next to the captures reads back to the same scene.
  auto again = sim::scene_from_file(tmp.path / "out" / "scene.json");
  ASSERT_TRUE(again) << again.error();
  EXPECT_EQ(sim::scene_to_json(*again)["objects"], sim::scene_to_json(*spec)["objects"]);
  EXPECT_EQ(sim::scene_to_json(*again)["clutter"], sim::scene_to_json(*spec)["clutter"]);
}

TEST(SimulateDataset, SceneJsonRoundTrips) {
  for (const auto& name : sim::preset_names()) {
    auto spec = sim::preset_scene(name);
    ASSERT_TRUE(spec) << spec.error();
    const json j = sim::scene_to_json(*spec);
    auto back = sim::scene_from_json(j);
    ASSERT_TRUE(back) << name << ": " << back.error();
    EXPECT_EQ(sim::scene_to_json(*back), j) << name;
    ASSERT_EQ(back->scene.objects.size(), spec->scene.objects.size());
    for (std::size_t i = 0; i < spec->scene.objects.size(); ++i) {
      const auto& a = spec->scene.objects[i];
      const auto& b = back->scene.objects[i];
      EXPECT_EQ(a.material_name, b.material_name);
      EXPECT_EQ(a.category, b.category);
      EXPECT_EQ(a.mat.model, b.mat.model);
      EXPECT_EQ(a.mat.layers.size(), b.mat.layers.size());
      for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(a.shape.centre_m[k], b.shape.centre_m[k]);
    }
  }
}

TEST(SimulateDataset, ThickPresetIsRecoverableByHalfSpaceInversion) {
  auto spec = sim::preset_scene("thick");
  ASSERT_TRUE(spec) << spec.error();
  auto cfg = dsp::parse_radar_config(spec->cfg_text, "paper");
  ASSERT_TRUE(cfg);
  for (const auto& o : spec->scene.objects) {
    const auto t = dsp::compute_truth(o, cfg->derived.wavelength_m, 60.4e9, 62.1e9);
    EXPECT_GE(t.range_m, 0.4 - 1e-9);
    EXPECT_LE(t.range_m, 1.8 + 1e-9);
    EXPECT_NEAR(t.incidence_deg, 0.0, 1e-9) << o.name;  // faces (or curves) toward the radar
    // Half-space bodies: Γ_f = |Γ₀| within 0.2 dB in power, so ε_app ≈ ε′ (loss adds a little).
    EXPECT_NEAR(20 * std::log10(t.fresnel_coefficient / t.material_gamma0), 0.0, 0.2) << o.name;
    ASSERT_TRUE(t.apparent_permittivity && t.relative_permittivity) << o.name;
    EXPECT_NEAR(*t.apparent_permittivity / *t.relative_permittivity, 1.0, 0.1) << o.name;
  }
}

TEST(SimulateDataset, PresetTruthAgreesWithTheGeometryNormalisation) {
  // What the EM estimator computes from the hint at the true range and angle must be the truth's
  // σ_PEC, or the preset would bias the `geometry` normalisation by construction.
  for (const auto& name : sim::preset_names()) {
    auto spec = sim::preset_scene(name);
    ASSERT_TRUE(spec);
    auto cfg = dsp::parse_radar_config(spec->cfg_text, "paper");
    ASSERT_TRUE(cfg);
    const double lambda = cfg->derived.wavelength_m;
    for (const auto& o : spec->scene.objects) {
      const auto t = dsp::compute_truth(o, lambda, 60.4e9, 62.1e9);
      const double assumed = dsp::effective_rcs_m2(dsp::place_for_measurement(t.geometry, t.range_m, t.angle_deg),
                                                   dsp::material::pec(), lambda);
      EXPECT_NEAR(10 * std::log10(assumed / t.sigma_pec_m2), 0.0, 0.01) << name << "/" << o.name;
    }
  }
}

struct bad_scene_case {
  const char* name;
  const char* scene;
  const char* expect;
};

// Readable test names in ctest instead of a byte dump.
void PrintTo(const bad_scene_case& c, std::ostream* os) { *os << c.name; }

class SceneJsonRejects : public ::testing::TestWithParam<bad_scene_case> {};

TEST_P(SceneJsonRejects, NamingTheField) {
  const auto& c = GetParam();
  auto spec = sim::scene_from_json(json::parse(c.scene));
  ASSERT_FALSE(spec) << c.name;
  EXPECT_NE(spec.error().find(c.expect), std::string::npos) << spec.error();
}

#define SPHERE R"("shape": {"shape": "sphere", "radius_m": 0.03})"
INSTANTIATE_TEST_SUITE_P(
    Cases, SceneJsonRejects,
    ::testing::Values(
        bad_scene_case{"negative_radius",
                       R"({"objects": [{"material": "metal", "range_m": 1, )" SPHERE R"(},
                                       {"material": "metal", "range_m": 2, )" SPHERE R"(},
                                       {"material": "metal", "range_m": 1, "shape": {"shape": "cylinder", "radius_m": -0.02, "height_m": 0.1}}]})",
                       "scene.objects[2].shape.radius_m must be > 0 (got -0.02)"},
        bad_scene_case{"missing_height", R"({"objects": [{"material": "metal", "range_m": 1, "shape": {"shape": "cylinder", "radius_m": 0.02}}]})",
                       "scene.objects[0].shape.height_m is missing"},
        bad_scene_case{"unknown_shape", R"({"objects": [{"material": "metal", "range_m": 1, "shape": {"shape": "cone"}}]})",
                       "scene.objects[0].shape.shape 'cone' is not one of"},
        bad_scene_case{"unknown_material", R"({"objects": [{"material": "kryptonite", "range_m": 1, )" SPHERE R"(}]})",
                       "scene.objects[0].material 'kryptonite' is not a known material"},
        bad_scene_case{"gain_medium", R"({"objects": [{"material": {"eps": [4, 0.3]}, "range_m": 1, )" SPHERE R"(}]})",
                       "scene.objects[0].material.eps[1] must be ≤ 0"},
        bad_scene_case{"typo", R"({"objects": [{"material": "metal", "range_m": 1, "colour": "red", )" SPHERE R"(}]})",
                       "scene.objects[0].colour is not a known field"},
        bad_scene_case{"no_position", R"({"objects": [{"material": "metal", )" SPHERE R"(}]})",
                       "scene.objects[0] needs exactly one of position_m"},
        bad_scene_case{"bad_position", R"({"objects": [{"material": "metal", "position_m": [0, 1], )" SPHERE R"(}]})",
                       "scene.objects[0].position_m must be an array of three numbers"},
        bad_scene_case{"inside_radar", R"({"objects": [{"material": "metal", "position_m": [0, 0.01, 0], )" SPHERE R"(}]})",
                       "scene.objects[0]: the body reaches within 1 cm of the radar"},
        bad_scene_case{"metal_wall", R"({"objects": [{"material": "metal", "range_m": 1, "wall": {"thickness_m": 0.001}, )" SPHERE R"(}]})",
                       "scene.objects[0].wall: a metal wall is opaque"},
        bad_scene_case{"wall_thickness", R"({"objects": [{"material": "pet", "range_m": 1, "wall": {"thickness_m": 0}, )" SPHERE R"(}]})",
                       "scene.objects[0].wall.thickness_m must be > 0"},
        bad_scene_case{"fill", R"({"objects": [{"material": "pet", "range_m": 1, "wall": {"thickness_m": 0.001, "fill": "beer"}, )" SPHERE R"(}]})",
                       "scene.objects[0].wall.fill 'beer' is not a known material"},
        bad_scene_case{"category", R"({"objects": [{"material": "pet", "category": "stuff", "range_m": 1, )" SPHERE R"(}]})",
                       "scene.objects[0].category must be one of"},
        bad_scene_case{"duplicate_name", R"({"objects": [{"name": "a", "material": "pet", "range_m": 1, )" SPHERE R"(},
                                                        {"name": "a", "material": "pet", "range_m": 2, )" SPHERE R"(}]})",
                       "scene.objects[1].name 'a' is used twice"},
        bad_scene_case{"unsafe_name", R"({"objects": [{"name": "../x", "material": "pet", "range_m": 1, )" SPHERE R"(}]})",
                       "scene.objects[0].name must be a string of letters"},
        bad_scene_case{"frames", R"({"frames": 0})", "scene.frames must be an integer in [1, 10000]"},
        bad_scene_case{"noise", R"({"noise_std_counts": -2})", "scene.noise_std_counts must be ≥ 0"},
        bad_scene_case{"clutter_rcs", R"({"clutter": [{"position_m": [0, 2, 0]}]})", "scene.clutter[0].rcs_m2 is missing"},
        bad_scene_case{"radar_cfg_missing", R"({"radar": {"cfg": "/nonexistent/radar.cfg"}})", "scene.radar.cfg: cannot read"},
        bad_scene_case{"radar_cfg_bad", R"({"radar": {"cfg_text": "channelCfg 15 7 0\n"}})", "scene.radar.cfg: "},
        bad_scene_case{"angle", R"({"objects": [{"material": "pet", "range_m": 1, "angle_deg": 120, )" SPHERE R"(}]})",
                       "scene.objects[0].angle_deg must be within ±90°"}),
    [](const auto& info) { return std::string(info.param.name); });
#undef SPHERE

TEST(SimulateDataset, UnknownPresetListsTheKnownOnes) {
  auto p = sim::preset_scene("nope");
  ASSERT_FALSE(p);
  EXPECT_NE(p.error().find("paper, thick, calibration"), std::string::npos);
}

TEST(SimulateDataset, CfgWithIqOrderNeedsAdcbufCfg) {
  auto no = sim::cfg_with_iq_order("channelCfg 15 7 0\n", dsp::iq_order::i_first);
  ASSERT_FALSE(no);
  EXPECT_NE(no.error().find("adcbufCfg"), std::string::npos);
  auto yes = sim::cfg_with_iq_order(sim::paper_config_text(), dsp::iq_order::q_first);
  ASSERT_TRUE(yes);
  EXPECT_EQ(*yes, std::string(sim::paper_config_text()));  // already Q first: byte-identical
}
