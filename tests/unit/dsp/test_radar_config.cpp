#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "llmaterial/dsp/radar_config.hpp"

using namespace llmaterial::dsp;

namespace {

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::ostringstream os;
  os << f.rdbuf();
  return os.str();
}

std::string paper_cfg_text() { return read_text(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg"); }

// Replaces the first line starting with `command` by `replacement`.
std::string with_line(std::string text, const std::string& command, const std::string& replacement) {
  std::istringstream in(text);
  std::ostringstream out;
  std::string line;
  bool done = false;
  while (std::getline(in, line)) {
    if (!done && line.rfind(command + " ", 0) == 0) {
      out << replacement << "\n";
      done = true;
    } else {
      out << line << "\n";
    }
  }
  EXPECT_TRUE(done) << command;
  return out.str();
}

}  // namespace

TEST(RadarConfig, PaperProfileDerivedQuantities) {
  auto cfg = parse_radar_config(paper_cfg_text(), "paper.cfg");
  ASSERT_TRUE(cfg) << cfg.error().message;
  const auto& d = cfg->derived;
  // formats.md §3.5: 66 MHz/us is realised as 65.974 MHz/us.
  EXPECT_NEAR(d.slope_hz_per_s / 1e12, 65.974, 5e-4);
  EXPECT_NEAR(d.start_freq_hz / 1e9, 60.0, 1e-6);
  EXPECT_NEAR(d.ramp_bandwidth_hz / 1e9, 3.958, 1e-3);
  EXPECT_NEAR(d.sampled_bandwidth_hz / 1e9, 1.689, 1e-3);
  EXPECT_NEAR(d.range_resolution_m, 0.0888, 5e-4);
  EXPECT_NEAR(d.max_range_m, 22.7, 0.05);
  EXPECT_NEAR(d.max_range_usable_m, 18.2, 0.05);
  EXPECT_NEAR(d.chirp_period_s * 1e6, 67.0, 1e-9);
  EXPECT_NEAR(d.loop_period_s * 1e6, 201.0, 1e-9);
  EXPECT_NEAR(d.wavelength_m * 1e3, 4.90, 0.01);
  EXPECT_NEAR(d.max_velocity_mps, 6.1, 0.05);
  EXPECT_NEAR(d.velocity_resolution_mps, 0.38, 0.01);
  EXPECT_NEAR(d.frame_active_s * 1e3, 6.432, 1e-3);
  EXPECT_EQ(d.num_samples, 256);
  EXPECT_EQ(d.num_rx, 4);
  EXPECT_EQ(d.num_slots, 3);
  EXPECT_EQ(d.num_loops, 32);
  EXPECT_EQ(d.num_virtual, 12);
  EXPECT_EQ(d.bytes_per_chirp, 4096u);
  EXPECT_EQ(d.bytes_per_frame, 393216u);
  EXPECT_TRUE(cfg->q_first);
  EXPECT_FALSE(cfg->interleaved);
}

TEST(RadarConfig, VirtualChannelsFollowChirpMasks) {
  auto cfg = parse_radar_config(paper_cfg_text(), "paper.cfg");
  ASSERT_TRUE(cfg) << cfg.error().message;
  ASSERT_EQ(cfg->channels.size(), 12u);
  // Slots are TX0, TX2, TX1 (chirpCfg masks 1, 4, 2): v0-7 form the azimuth ULA at x = 0..7 d.
  const double d = cfg->antenna.spacing_m;
  EXPECT_EQ(cfg->channels[0].tx, 0);
  EXPECT_EQ(cfg->channels[4].tx, 2);
  EXPECT_EQ(cfg->channels[8].tx, 1);
  for (int v = 0; v < 8; ++v) EXPECT_NEAR(cfg->channels[v].x_m, v * d, 1e-12) << v;
  EXPECT_NEAR(cfg->channels[8].z_m, 0.0, 1e-12);
  EXPECT_NEAR(cfg->channels[0].z_m, -d, 1e-12);
  const auto az = cfg->azimuth_channels();
  ASSERT_EQ(az.size(), 8u);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(az[i], i);

  // Swap the order to TX0, TX1, TX2: the ULA is then v0-3 and v8-11.
  std::string text = with_line(paper_cfg_text(), "chirpCfg 1", "chirpCfg 1 1 0 0 0 0 0 2");
  text = with_line(text, "chirpCfg 2", "chirpCfg 2 2 0 0 0 0 0 4");
  auto swapped = parse_radar_config(text, "swapped.cfg");
  ASSERT_TRUE(swapped) << swapped.error().message;
  const auto az2 = swapped->azimuth_channels();
  const std::vector<int> expected{0, 1, 2, 3, 8, 9, 10, 11};
  EXPECT_EQ(az2, expected);
}

TEST(RadarConfig, RealCaptureConfigsParse) {
  for (const char* name : {"mmrobot_iwr1443.cfg", "uw_awr16xx.cfg"}) {
    const std::string path = std::string(LLMATERIAL_SHARED_DIR) + "/data/real/" + name;
    const std::string text = read_text(path);
    if (text.empty()) GTEST_SKIP() << "missing " << path;
    auto cfg = parse_radar_config(text, name);
    ASSERT_TRUE(cfg) << cfg.error().message;
    EXPECT_NEAR(cfg->derived.start_freq_hz / 1e9, 77.0, 1e-3);
    EXPECT_EQ(cfg->derived.num_samples, 256);
    EXPECT_EQ(cfg->derived.num_rx, 4);
    EXPECT_EQ(cfg->derived.num_slots, 1);
  }
  auto robot = parse_radar_config(read_text(std::string(LLMATERIAL_SHARED_DIR) + "/data/real/mmrobot_iwr1443.cfg"), "r.cfg");
  ASSERT_TRUE(robot);
  EXPECT_TRUE(robot->interleaved);
  EXPECT_FALSE(robot->q_first);
  EXPECT_EQ(robot->derived.num_loops, 8);
  // README: 0.0976 m per range bin with this profile.
  EXPECT_NEAR(robot->derived.range_bin_m, 0.0976, 5e-4);
  EXPECT_EQ(robot->channels[0].tx_mask, 3);
}

TEST(RadarConfig, FingerprintIgnoresLayoutButNotRfChain) {
  auto a = parse_radar_config(paper_cfg_text(), "a.cfg");
  auto b = parse_radar_config(with_line(paper_cfg_text(), "adcbufCfg", "adcbufCfg -1 0 0 1 1"), "b.cfg");
  auto c = parse_radar_config(with_line(paper_cfg_text(), "profileCfg", "profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 30"), "c.cfg");
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->fingerprint(), b->fingerprint());  // I/Q order is not part of the RF chain
  EXPECT_NE(a->fingerprint(), c->fingerprint());  // RX gain is
  EXPECT_EQ(a->fingerprint().size(), 16u);
}

struct bad_cfg_case {
  const char* name;
  const char* command;
  const char* replacement;
  const char* expect_in_message;
};

class RadarConfigRejects : public ::testing::TestWithParam<bad_cfg_case> {};

TEST_P(RadarConfigRejects, WithFileLineAndReason) {
  const auto& c = GetParam();
  auto cfg = parse_radar_config(with_line(paper_cfg_text(), c.command, c.replacement), "bad.cfg");
  ASSERT_FALSE(cfg) << c.name;
  EXPECT_EQ(cfg.error().kind, error_kind::invalid_config);
  EXPECT_NE(cfg.error().message.find("bad.cfg:"), std::string::npos) << cfg.error().message;
  EXPECT_NE(cfg.error().message.find(c.expect_in_message), std::string::npos) << cfg.error().message;
}

INSTANTIATE_TEST_SUITE_P(
    Cases, RadarConfigRejects,
    ::testing::Values(
        bad_cfg_case{"adc_window_past_ramp", "profileCfg", "profileCfg 0 60 7 40 60 0 0 66 1 256 10000 0 0 158", "ends past rampEndTime"},
        bad_cfg_case{"tx_not_enabled", "channelCfg", "channelCfg 15 5 0", "does not enable"},
        bad_cfg_case{"three_rx_two_lanes", "channelCfg", "channelCfg 7 7 0", "3 RX enabled"},
        bad_cfg_case{"not_a_number", "profileCfg", "profileCfg 0 60 7 6 60 0 0 sixty 1 256 10000 0 0 158", "is not a number"},
        bad_cfg_case{"arg_count", "frameCfg", "frameCfg 0 2 32 0 100", "takes 7 arguments"},
        bad_cfg_case{"outside_band", "profileCfg", "profileCfg 0 65 7 6 60 0 0 66 1 256 10000 0 0 158", "outside the 57-64 GHz band"},
        bad_cfg_case{"sweep_past_vco", "profileCfg", "profileCfg 0 62 7 6 60 0 0 66 1 256 10000 0 0 158", "leaves both VCO ranges"},
        bad_cfg_case{"frame_too_short", "frameCfg", "frameCfg 0 2 32 0 5 1 0", "longer than framePeriodicity"},
        bad_cfg_case{"chirp_not_defined", "frameCfg", "frameCfg 0 3 32 0 100 1 0", "no chirpCfg defines it"},
        bad_cfg_case{"loops_range", "frameCfg", "frameCfg 0 2 300 0 100 1 0", "numLoops 300"},
        bad_cfg_case{"profile_ref", "chirpCfg", "chirpCfg 0 0 1 0 0 0 0 1", "refers to profile 1"},
        bad_cfg_case{"lvds_format", "lvdsStreamCfg", "lvdsStreamCfg -1 0 4 0", "does not stream plain ADC"}),
    [](const auto& info) { return std::string(info.param.name); });

TEST(RadarConfig, RejectsEmptyAndBinaryInput) {
  auto empty = parse_radar_config("% only a comment\n\n", "empty.cfg");
  ASSERT_FALSE(empty);
  EXPECT_NE(empty.error().message.find("no commands found"), std::string::npos);
  std::string binary("\x01\x00\x00\x00\xb0\x05", 6);
  auto bin = parse_radar_config(binary, "capture.bin");
  ASSERT_FALSE(bin);
  EXPECT_NE(bin.error().message.find("not a text .cfg"), std::string::npos);
  auto missing = parse_radar_config("channelCfg 15 7 0\nadcCfg 2 1\n", "partial.cfg");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("missing profileCfg"), std::string::npos);
}

TEST(RadarConfig, UnknownCommandsWarnButParse) {
  auto cfg = parse_radar_config(paper_cfg_text() + "fancyNewCmd 1 2 3\n", "x.cfg");
  ASSERT_TRUE(cfg) << cfg.error().message;
  ASSERT_FALSE(cfg->warnings.empty());
  EXPECT_NE(cfg->warnings.back().find("fancyNewCmd"), std::string::npos);
}
