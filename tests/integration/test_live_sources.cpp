// Live sources end to end (docs/api.md §14): the in-process daemon, the emulated DCA1000 on
// 127.0.0.2 and the emulated radar CLI on a real pty, real UDP and a real WebSocket client.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <sys/wait.h>

#include <atomic>
#include <cmath>
#include <set>

#include "daemon_fixture.hpp"
#include "llmaterial/ingest/dca1000_emulator.hpp"
#include "llmaterial/ingest/live_source.hpp"
#include "llmaterial/ingest/radar_emulator.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace {

using namespace llmaterial_test;
using namespace std::chrono_literals;

std::uint16_t free_udp_port() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

std::string demo_cfg() { return read_file(demo().demo.cfg_path); }
fs::path demo_capture_path(const std::string& object) { return demo().dir.path / demo().object(object).capture; }

/// Reads WebSocket messages until `done` says so or `limit` passes; returns them all.
std::vector<json> read_until(ws_reader& r, const std::function<bool(const json&)>& done, std::chrono::seconds limit = 20s) {
  std::vector<json> got;
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end && got.size() < 5000) {
    beast::flat_buffer buf;
    boost::system::error_code ec;
    r.ws.read(buf, ec);
    if (ec) break;
    got.push_back(json::parse(beast::buffers_to_string(buf.data())));
    if (done(got.back())) break;
  }
  return got;
}

class LiveSources : public Daemon {
 protected:
  json wait_state(const std::string& id, const std::string& state, std::chrono::milliseconds limit = 10000ms) {
    json st;
    const auto end = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < end) {
      st = call("GET", "/sources/" + id).body;
      if (st.value("state", "") == state) return st;
      std::this_thread::sleep_for(20ms);
    }
    return st;
  }
};

TEST_F(LiveSources, ReplayGivesOneParametersMessagePerFrameWithTheNumbersOfAnUpload) {
  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["parameters", "source_status"]})");
  const fs::path capture = demo_capture_path("glass_bottle");
  json body = {{"type", "replay"}, {"capture", capture.string()}, {"cfg", demo_cfg()}, {"speed", 5.0},
               {"geometry", json::parse(demo().geometry("glass_bottle"))}};
  auto r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const std::string id = r.body["id"];
  std::map<std::uint64_t, json> params;
  bool stopped = false;
  read_until(reader, [&](const json& m) {
    if (m["type"] == "parameters" && m.value("source", "") == id) params[m["frame"].get<std::uint64_t>()] = m;
    if (m["type"] == "source_status" && m.value("source", "") == id && m["state"] == "stopped") stopped = true;
    return stopped;
  });
  ASSERT_TRUE(stopped);
  const std::size_t frames = demo().object("glass_bottle").bytes / pipeline::parse_config(demo_cfg(), "radar.cfg")->derived.bytes_per_frame;
  ASSERT_EQ(params.size(), frames);  // one per frame, numbered 0 … N−1
  EXPECT_EQ(params.begin()->first, 0u);
  EXPECT_EQ(params.rbegin()->first, frames - 1);
  EXPECT_FALSE(params.begin()->second.contains("loss"));

  // Frame 2 alone, analysed the way an upload is: the same numbers.
  auto cfg = pipeline::parse_config(demo_cfg(), "radar.cfg");
  ASSERT_TRUE(cfg);
  auto whole = pipeline::capture_stream_bytes(*pipeline::read_capture(capture));
  ASSERT_TRUE(whole);
  const std::size_t fb = cfg->derived.bytes_per_frame;
  pipeline::capture_data one;
  one.bytes.assign(whole->begin() + static_cast<std::ptrdiff_t>(2 * fb), whole->begin() + static_cast<std::ptrdiff_t>(3 * fb));
  one.name = "frame 2";
  pipeline::analyze_options ao;
  ao.geometry = pipeline::geometry_from_json(json::parse(demo().geometry("glass_bottle"))).value();
  // (this daemon has no calibration: the source and the upload are both uncalibrated)
  auto a = pipeline::analyze(*cfg, one, ao);
  ASSERT_TRUE(a) << a.error().text();
  const json want = pipeline::analysis_to_json(*a)["parameters"];
  const json& got = params[2]["parameters"];
  for (const auto& [k, v] : want.items()) {
    if (!v.is_number()) {
      EXPECT_EQ(got[k], v) << k;
      continue;
    }
    EXPECT_DOUBLE_EQ(got[k].get<double>(), v.get<double>()) << k;
  }
  auto st = call("GET", "/sources/" + id);
  ASSERT_EQ(st.status, 200);
  EXPECT_EQ(st.body["state"], "stopped");
  EXPECT_EQ(st.body["counters"]["frames"], frames);
  EXPECT_EQ(st.body["counters"]["frames_analyzed"].get<std::uint64_t>() + st.body["counters"]["frames_skipped"].get<std::uint64_t>(), frames);
  EXPECT_EQ(st.body["counters"]["lost_bytes"], 0);
}

TEST_F(LiveSources, Dca1000WithItsRadarCliStreamsThroughTheDaemonAndStopsCleanly) {
  ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_udp_port(), free_udp_port()};
  auto cfg = pipeline::parse_config(demo_cfg(), "radar.cfg");
  ASSERT_TRUE(cfg);
  auto bytes = pipeline::capture_stream_bytes(*pipeline::read_capture(demo_capture_path("metal_box")));
  ASSERT_TRUE(bytes);
  ingest::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = *bytes;
  eo.frame_bytes = cfg->derived.bytes_per_frame;
  eo.frame_period_s = 0.05;
  eo.wait_for_sensor = true;
  auto dca = ingest::dca1000_emulator::start(eo);
  ASSERT_TRUE(dca) << dca.error().text();
  std::atomic<bool> recording_at_start{false};
  ingest::radar_emulator_options ro;
  auto* d = dca->get();
  ro.on_sensor_start = [&, d] {
    recording_at_start = d->stats().recording;  // RECORD_START came first
    d->sensor(true);
  };
  ro.on_sensor_stop = [d] { d->sensor(false); };
  auto radar = ingest::radar_emulator::start(ro);
  ASSERT_TRUE(radar) << radar.error().text();

  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["parameters", "maps"]})");
  json body = {{"type", "dca1000"}, {"cfg", demo_cfg()}, {"cfg_name", "radar.cfg"}, {"dca_ip", addr.dca_ip}, {"host_ip", addr.host_ip},
               {"config_port", addr.config_port}, {"data_port", addr.data_port}, {"serial_port", (*radar)->device()},
               {"stop_grace_ms", 300}};
  auto r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const std::string id = r.body["id"];
  int params = 0, maps = 0;
  std::int64_t last_frame = -1;
  read_until(reader, [&](const json& m) {
    if (m.value("source", "") != id) return false;
    if (m["type"] == "parameters") {
      ++params;
      EXPECT_GT(m["frame"].get<std::int64_t>(), last_frame);
      last_frame = m["frame"];
      EXPECT_GT(m["parameters"]["snr_db"].get<double>(), 20.0);  // the metal box, seen
    }
    if (m["type"] == "maps") {
      ++maps;
      EXPECT_EQ(m["rd"]["unit"], "dB");
    }
    return params >= 10 && maps >= 1;
  });
  ASSERT_GE(params, 10);
  ASSERT_GE(maps, 1);
  EXPECT_TRUE(recording_at_start);
  // The cfg went over the CLI without comments, sensorStart last (after RECORD_START, above).
  const auto lines = (*radar)->received();
  ASSERT_FALSE(lines.empty());
  for (const auto& l : lines) EXPECT_NE(l.rfind("%", 0), 0u) << l;
  EXPECT_EQ(lines.back(), "sensorStart");
  auto st = call("GET", "/sources/" + id);
  EXPECT_EQ(st.body["state"], "streaming");
  EXPECT_EQ(st.body["fpga_version"], "2.9");
  for (const char* k : {"packets", "bytes", "lost_packets", "lost_bytes", "out_of_order", "duplicates", "frames", "frames_with_loss", "fps", "dsp_ms_p50", "kernel_drops"})
    EXPECT_TRUE(st.body["counters"].contains(k)) << k;
  EXPECT_EQ(st.body["counters"]["lost_packets"], 0);
  EXPECT_GT(st.body["counters"]["fps"].get<double>(), 5.0);

  auto del = call("DELETE", "/sources/" + id);
  ASSERT_EQ(del.status, 200) << del.raw;
  EXPECT_EQ(del.body["state"], "stopped");
  EXPECT_FALSE((*radar)->sensor_running());
  EXPECT_FALSE((*dca)->stats().recording);
  EXPECT_EQ(call("GET", "/sources/" + id).status, 404);
}

TEST_F(LiveSources, FramesWithLossAreLeftOutUnlessAskedForAndThenCarryTheirLoss) {
  ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_udp_port(), free_udp_port()};
  auto cfg = pipeline::parse_config(demo_cfg(), "radar.cfg");
  auto bytes = pipeline::capture_stream_bytes(*pipeline::read_capture(demo_capture_path("metal_box")));
  ASSERT_TRUE(cfg && bytes);
  ingest::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = *bytes;
  eo.frame_bytes = cfg->derived.bytes_per_frame;
  eo.frame_period_s = 0.03;
  eo.loss = 0.004;  // about one frame in two touched (270 datagrams a frame)
  eo.seed = 5;
  auto dca = ingest::dca1000_emulator::start(eo);
  ASSERT_TRUE(dca);
  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["parameters"]})");
  for (bool include : {false, true}) {
    json body = {{"type", "dca1000"}, {"cfg", demo_cfg()}, {"dca_ip", addr.dca_ip}, {"host_ip", addr.host_ip},
                 {"config_port", addr.config_port}, {"data_port", addr.data_port}, {"include_lossy", include}, {"stop_grace_ms", 200}};
    auto r = call("POST", "/sources", body.dump());
    ASSERT_EQ(r.status, 201) << r.raw;
    const std::string id = r.body["id"];
    int params = 0, with_loss = 0;
    read_until(reader, [&](const json& m) {
      if (m["type"] != "parameters" || m.value("source", "") != id) return false;
      ++params;
      if (m.contains("loss")) {
        ++with_loss;
        EXPECT_GT(m["loss"]["bytes"].get<std::uint64_t>(), 0u);
      }
      return params >= 12;
    });
    auto st = call("DELETE", "/sources/" + id).body;
    ASSERT_GE(params, 12);
    EXPECT_GT(st["counters"]["frames_with_loss"].get<std::uint64_t>(), 0u);
    EXPECT_GT(st["counters"]["lost_packets"].get<std::uint64_t>(), 0u);
    if (include) {
      EXPECT_GT(with_loss, 0);
      EXPECT_EQ(st["counters"]["frames_excluded"], 0);
    } else {
      EXPECT_EQ(with_loss, 0);
      EXPECT_GT(st["counters"]["frames_excluded"].get<std::uint64_t>(), 0u);
    }
  }
}

TEST_F(LiveSources, RadarThatRefusesItsCfgPutsTheSourceInErrorNamingTheLine) {
  ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_udp_port(), free_udp_port()};
  ingest::dca1000_emulator_options eo;
  eo.address = addr;
  auto dca = ingest::dca1000_emulator::start(eo);
  ASSERT_TRUE(dca);
  auto radar = ingest::radar_emulator::start({});
  ASSERT_TRUE(radar);
  (*radar)->fail_command("profileCfg", -2, "Error: profile config failed");
  json body = {{"type", "dca1000"}, {"cfg", demo_cfg()}, {"cfg_name", "paper.cfg"}, {"dca_ip", addr.dca_ip}, {"host_ip", addr.host_ip},
               {"config_port", addr.config_port}, {"data_port", addr.data_port}, {"serial_port", (*radar)->device()}};
  auto r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const json st = wait_state(r.body["id"], "error");
  ASSERT_EQ(st["state"], "error") << st.dump();
  const std::string err = st["error"];
  EXPECT_NE(err.find("paper.cfg:"), std::string::npos) << err;
  EXPECT_NE(err.find("Error -2"), std::string::npos) << err;
  EXPECT_NE(err.find("profileCfg"), std::string::npos) << err;
  EXPECT_FALSE((*dca)->stats().recording);  // RECORD_START never went out
}

TEST_F(LiveSources, IdentifyNowAndRecordedBackgroundAndCalibrationFromALiveSource) {
  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["result"]})");
  // The demo's empty scene first: recorded as the source's background.
  json body = {{"type", "replay"}, {"capture", demo().demo.background_path.string()}, {"cfg", demo_cfg()}, {"speed", 4.0}, {"loop", true}};
  auto r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const std::string bg_id = r.body["id"];
  auto bg = call("POST", "/sources/" + bg_id + "/background", R"({"frames": 4})");
  ASSERT_EQ(bg.status, 200) << bg.raw;
  EXPECT_EQ(bg.body["frames"], 4);
  call("DELETE", "/sources/" + bg_id);

  // The sphere: a calibration recorded live agrees with the demo's, made from the same capture.
  body = {{"type", "replay"}, {"capture", (demo().dir.path / "calibration" / "sphere.bin").string()}, {"cfg", demo_cfg()},
          {"speed", 4.0}, {"loop", true}, {"background", demo().demo.background_path.string()}};
  r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const std::string sphere_id = r.body["id"];
  auto cal = call("POST", "/sources/" + sphere_id + "/calibration",
                  json({{"sphere_diameter_m", demo().demo.calibration.sphere_diameter_m}, {"frames", 4}, {"name", "live sphere"}}).dump());
  ASSERT_EQ(cal.status, 201) << cal.raw;
  const double k = cal.body["calibration"]["k_m2"], k_demo = demo().demo.calibration.k_m2;
  EXPECT_NEAR(k / k_demo, 1.0, 3 * demo().demo.calibration.k_rel_uncertainty) << k << " vs " << k_demo;
  bool active = false;
  const json calibrations = call("GET", "/calibrations").body;  // a named value: the loop must not run over a temporary
  for (const auto& c : calibrations["calibrations"])
    if (c["id"] == cal.body["id"]) active = c["active"].get<bool>();
  EXPECT_TRUE(active) << calibrations.dump().substr(0, 300);
  call("DELETE", "/sources/" + sphere_id);

  // An object, identified now on its last frames: the result comes over /ws tagged with the source.
  body = {{"type", "replay"}, {"capture", demo_capture_path("plastic_bottle").string()}, {"cfg", demo_cfg()}, {"speed", 4.0},
          {"loop", true}, {"background", demo().demo.background_path.string()}, {"geometry", json::parse(demo().geometry("plastic_bottle"))}};
  r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const std::string id = r.body["id"];
  json st;
  for (int i = 0; i < 200; ++i) {
    st = call("GET", "/sources/" + id).body;
    if (st["counters"]["frames_analyzed"].get<int>() >= 4) break;
    std::this_thread::sleep_for(20ms);
  }
  EXPECT_EQ(st["calibration"], cal.body["id"]);  // the active calibration, now the live one
  auto job = call("POST", "/sources/" + id + "/identify", R"({"frames": 4})");
  ASSERT_EQ(job.status, 202) << job.raw;
  json result;
  read_until(reader, [&](const json& m) {
    if (m["type"] == "result" && m["job"] == job.body["job"]) result = m;
    return !result.is_null();
  });
  ASSERT_FALSE(result.is_null());
  EXPECT_EQ(result["source"], id);
  EXPECT_EQ(result["frames"].size(), 2u);
  EXPECT_TRUE(result["result"]["identification"]["material"].is_string());
  EXPECT_TRUE(result["result"]["parameters"]["fresnel_coefficient"].is_number());
  EXPECT_EQ(result["result"]["flags"]["calibrated"], true);
  auto hist = call("GET", "/identifications/" + std::to_string(result["id"].get<long long>()));
  EXPECT_EQ(hist.status, 200);
  call("DELETE", "/sources/" + id);
}

TEST_F(LiveSources, AFolderReplaysEveryCaptureInOrderAndIdentifyEveryNFramesRunsByItself) {
  // A folder of two captures (and a _Raw_1 continuation, which is not a capture of its own).
  temp_dir folder;
  const std::string a = demo().capture("ceramic_cup"), b = demo().capture("metal_box");
  std::ofstream(folder.path / "a_Raw_0.bin", std::ios::binary) << a.substr(0, a.size() / 2);
  std::ofstream(folder.path / "a_Raw_1.bin", std::ios::binary) << a.substr(a.size() / 2);
  std::ofstream(folder.path / "b.bin", std::ios::binary) << b;
  const std::size_t fb = pipeline::parse_config(demo_cfg(), "radar.cfg")->derived.bytes_per_frame;
  const std::size_t frames = a.size() / fb + b.size() / fb;
  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["parameters", "result", "source_status"]})");
  json body = {{"type", "replay"}, {"capture", folder.path.string()}, {"cfg", demo_cfg()}, {"speed", 5.0},
               {"identify_every", 4}, {"identify_frames", 4}};
  auto r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201) << r.raw;
  const std::string id = r.body["id"];
  std::set<std::uint64_t> seen;
  int results = 0;
  bool stopped = false;
  read_until(reader, [&](const json& m) {
    if (m.value("source", "") != id) return false;
    // Per-frame messages carry "frame"; an identify job's own parameters carry "job" instead.
    if (m["type"] == "parameters" && m.contains("frame")) seen.insert(m["frame"].get<std::uint64_t>());
    if (m["type"] == "result") {
      ++results;
      EXPECT_EQ(m["kind"], "identify");
    }
    if (m["type"] == "source_status" && m["state"] == "stopped") stopped = true;
    return stopped && results >= 1;
  });
  EXPECT_TRUE(stopped);
  EXPECT_EQ(seen.size(), frames);
  EXPECT_GE(results, 1);  // nobody asked: identify_every did
}

TEST_F(LiveSources, BadRequestsAreRefusedWithTheFieldAndNothingStarts) {
  const std::string cfg = demo_cfg();
  struct bad {
    json body;
    int status;
    std::string says;
  };
  const std::vector<bad> cases = {
      {json::array(), 400, "JSON object"},
      {{{"type", "usb"}, {"cfg", cfg}}, 400, "type must be"},
      {{{"type", "replay"}, {"capture", "/x.bin"}}, 400, "cfg must be"},
      {{{"type", "replay"}, {"cfg", "profileCfg 0 60 7\n"}, {"capture", "/x.bin"}}, 422, ""},
      {{{"type", "replay"}, {"cfg", cfg}, {"capture", "/no/such/capture.bin"}}, 404, "no such capture"},
      {{{"type", "replay"}, {"cfg", cfg}, {"capture", 5}}, 400, "capture must be"},
      {{{"type", "replay"}, {"cfg", cfg}, {"capture", "/x.bin"}, {"speed", -1}}, 400, "speed"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"dca_ip", "192.168.33"}}, 400, "dca_ip"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"data_port", 70000}}, 400, "data_port"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"config_port", 5000}, {"data_port", 5000}}, 400, "must differ"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"average", 0}}, 400, "average"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"options", {{"layout", "auto"}}}}, 400, "layout auto"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"frobnicate", 1}}, 400, "unknown field 'frobnicate'"},
      {{{"type", "dca1000"}, {"cfg", cfg}, {"calibration", 12345}}, 404, ""},
  };
  for (const auto& c : cases) {
    auto r = call("POST", "/sources", c.body.dump());
    EXPECT_EQ(r.status, c.status) << c.body.dump().substr(0, 120) << " → " << r.raw;
    if (!c.says.empty()) EXPECT_NE(r.raw.find(c.says), std::string::npos) << r.raw;
  }
  EXPECT_EQ(call("POST", "/sources", "{not json").status, 400);
  EXPECT_EQ(call("GET", "/sources").body["sources"].size(), 0u);
  EXPECT_EQ(call("GET", "/sources/src-999").status, 404);
  EXPECT_EQ(call("PUT", "/sources").status, 405);
  // A DCA1000 that is not there: the source exists, in error, saying what to check.
  json body = {{"type", "dca1000"}, {"cfg", cfg}, {"dca_ip", "127.0.0.9"}, {"host_ip", "127.0.0.1"},
               {"config_port", free_udp_port()}, {"data_port", free_udp_port()}};
  auto r = call("POST", "/sources", body.dump());
  ASSERT_EQ(r.status, 201);
  const json st = wait_state(r.body["id"], "error", 8000ms);
  EXPECT_NE(st.value("error", "").find("no answer from the DCA1000 at 127.0.0.9"), std::string::npos) << st.dump();
  EXPECT_EQ(call("POST", "/sources/" + r.body["id"].get<std::string>() + "/frobnicate", "{}").status, 404);
  EXPECT_EQ(call("DELETE", "/sources/" + r.body["id"].get<std::string>()).status, 200);
}

}  // namespace

namespace {

using namespace llmaterial_test;
using namespace std::chrono_literals;

// Runs the CLI, returns (exit code, stdout).
std::pair<int, std::string> run_cli(const std::string& args) {
  const std::string cmd = std::string(LLMATERIAL_CLI) + " " + args + " 2>/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  while (p && fgets(buf, sizeof buf, p)) out += buf;
  const int status = p ? pclose(p) : -1;
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

TEST(LiveCli, RecordWritesTheStreamWithALossReport) {
  temp_dir tmp;
  auto cfg = pipeline::parse_config(demo_cfg(), "radar.cfg");
  auto bytes = pipeline::capture_stream_bytes(*pipeline::read_capture(demo_capture_path("metal_box")));
  ASSERT_TRUE(cfg && bytes);
  const std::size_t fb = cfg->derived.bytes_per_frame;
  std::ofstream(tmp.path / "radar.cfg") << demo_cfg();
  for (double loss : {0.0, 0.01}) {
    ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_udp_port(), free_udp_port()};
    ingest::dca1000_emulator_options eo;
    eo.address = addr;
    eo.stream = *bytes;
    eo.frame_bytes = fb;
    eo.frame_period_s = 0.02;
    eo.loss = loss;
    eo.seed = 3;
    auto emu = ingest::dca1000_emulator::start(eo);
    ASSERT_TRUE(emu);
    const fs::path out = tmp.path / ("rec" + std::to_string(loss) + ".bin");
    auto [code, text] = run_cli("record --cfg " + (tmp.path / "radar.cfg").string() + " --out " + out.string() +
                                " --dca-ip 127.0.0.2 --host-ip 127.0.0.1 --config-port " + std::to_string(addr.config_port) +
                                " --data-port " + std::to_string(addr.data_port) + " --frames 5 --stop-grace-ms 200 --json");
    ASSERT_EQ(code, 0) << text;
    const json report = json::parse(text);
    EXPECT_EQ(report["frames"], 5);
    EXPECT_EQ(fs::file_size(out), 5 * fb);
    EXPECT_FALSE(fs::exists(out.string() + ".part"));
    const std::string got = read_file(out);
    if (loss == 0) {
      EXPECT_EQ(report["lost_packets"], 0);
      // The emulator loops its 8-frame capture from frame 0: the file is its first 5 frames.
      EXPECT_TRUE(std::equal(got.begin(), got.end(), reinterpret_cast<const char*>(bytes->data())));
    } else {
      EXPECT_GT(report["lost_packets"].get<int>(), 0);
      EXPECT_GT(report["frames_with_loss"].get<int>(), 0);
    }
  }
  // No DCA1000 there: exit code 4 (the device), one line, no file.
  auto [code, text] = run_cli("record --cfg " + (tmp.path / "radar.cfg").string() + " --out " + (tmp.path / "none.bin").string() +
                              " --dca-ip 127.0.0.9 --host-ip 127.0.0.1 --config-port " + std::to_string(free_udp_port()) +
                              " --data-port " + std::to_string(free_udp_port()) + " --frames 2");
  EXPECT_EQ(code, 4);
  EXPECT_FALSE(fs::exists(tmp.path / "none.bin"));
  EXPECT_FALSE(fs::exists(tmp.path / "none.bin.part"));
}

TEST(LiveCli, EmulateStreamsACaptureThatASourceReceivesByteForByte) {
  temp_dir tmp;
  auto cfg = pipeline::parse_config(demo_cfg(), "radar.cfg");
  auto bytes = pipeline::capture_stream_bytes(*pipeline::read_capture(demo_capture_path("glass_cup")));
  ASSERT_TRUE(cfg && bytes);
  const std::size_t fb = cfg->derived.bytes_per_frame;
  std::ofstream(tmp.path / "radar.cfg") << demo_cfg();
  ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_udp_port(), free_udp_port()};
  std::thread emulator([&] {
    run_cli("emulate --capture " + demo_capture_path("glass_cup").string() + " --cfg " + (tmp.path / "radar.cfg").string() +
            " --config-port " + std::to_string(addr.config_port) + " --data-port " + std::to_string(addr.data_port) +
            " --fps 50 --seconds 4");
  });
  std::this_thread::sleep_for(500ms);  // the emulator binds its port (a source retries 3 × 1 s anyway)
  std::mutex mu;
  std::vector<std::vector<std::byte>> frames;
  ingest::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = fb;
  so.stop_grace = 200ms;
  auto src = ingest::start_dca1000_source(so, [&](const ingest::source_frame& f) {
    std::lock_guard lk(mu);
    if (frames.size() < 12) frames.emplace_back(f.bytes.begin(), f.bytes.end());
  });
  for (int i = 0; i < 300; ++i) {
    {
      std::lock_guard lk(mu);
      if (frames.size() >= 12) break;
    }
    std::this_thread::sleep_for(10ms);
  }
  src->stop();
  src->join();
  emulator.join();
  std::lock_guard lk(mu);
  ASSERT_EQ(frames.size(), 12u) << src->status().error;
  const std::size_t n = bytes->size() / fb;
  for (std::size_t f = 0; f < frames.size(); ++f)
    EXPECT_TRUE(std::equal(frames[f].begin(), frames[f].end(), bytes->begin() + static_cast<std::ptrdiff_t>((f % n) * fb))) << f;
}

}  // namespace
