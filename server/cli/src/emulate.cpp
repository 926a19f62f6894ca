// `llmaterial emulate`: a DCA1000 (UDP) and, with --pty, the radar's CLI (a pseudo-terminal) on
// this machine, streaming a capture — or a simulated demo object — as real datagrams, so the live
// path runs without hardware. With --daemon it also starts the matching source in a running
// `llmaterial serve` and removes it again on exit (docs/live.md).
#include <CLI/CLI.hpp>

#include <csignal>
#include <cstdio>
#include <iostream>
#include <thread>

#include <nlohmann/json.hpp>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/ingest/dca1000_emulator.hpp"
#include "llmaterial/ingest/radar_emulator.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/sim/demo_dataset.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

// A capture's stream: the file (its _Raw_N siblings joined, per-packet framing removed) or a
// simulated object of the demo scene.
pipeline::result<std::vector<std::byte>> stream_of(const emulate_cli& o, std::string& cfg_text, std::string& what) {
  if (!o.capture.empty()) {
    auto cap = pipeline::read_capture(o.capture);
    if (!cap) return tl::unexpected(cap.error());
    auto bytes = pipeline::capture_stream_bytes(*cap);  // the emulator holds the whole stream to loop it
    if (!bytes) return tl::unexpected(bytes.error());
    what = o.capture;
    if (dsp::looks_framed(*bytes)) {
      auto un = dsp::unframe_records(*bytes);
      if (!un) return tl::unexpected(pipeline::from_dsp(un.error(), o.capture));
      return std::move(un->bytes);
    }
    return std::move(*bytes);
  }
  // No capture: the demo scene's object, simulated into a temporary folder.
  char tmpl[] = "/tmp/llmaterial-emulate-XXXXXX";
  if (!mkdtemp(tmpl)) return pipeline::fail(pipeline::error_kind::io, "cannot make a temporary folder");
  const fs::path dir = tmpl;
  auto demo = sim::prepare_demo(dir, "paper");
  if (!demo) return tl::unexpected(demo.error());
  for (const auto& c : demo->summary.captures) {
    if (c.name != o.object) continue;
    auto cap = pipeline::read_capture(dir / c.capture);
    if (!cap) return tl::unexpected(cap.error());
    auto bytes = pipeline::capture_stream_bytes(*cap);
    if (!bytes) return tl::unexpected(bytes.error());
    auto text = pipeline::read_text_file(demo->cfg_path);
    if (!text) return pipeline::fail(pipeline::error_kind::io, text.error());
    if (o.cfg.empty()) cfg_text = *text;
    what = "simulated " + o.object + " (demo scene)";
    std::error_code ec;
    fs::remove_all(dir, ec);
    return std::move(*bytes);
  }
  std::string names;
  for (const auto& c : demo->summary.captures) names += (names.empty() ? "" : ", ") + c.name;
  std::error_code ec;
  fs::remove_all(dir, ec);
  return pipeline::fail(pipeline::error_kind::invalid_argument, "no object '" + o.object + "' in the demo scene (" + names + ")", "--object");
}

}  // namespace

void add_emulate_options(CLI::App* cmd, emulate_cli& o) {
  cmd->add_option("--capture", o.capture, "capture to stream (.bin; default: a simulated object of the demo scene)");
  cmd->add_option("--object", o.object, "demo object to simulate when no --capture is given")->capture_default_str();
  cmd->add_option("--cfg", o.cfg, "radar .cfg of the capture (default: the demo's, config/iwr6843isk_paper.cfg)");
  cmd->add_option("--dca-ip", o.address.dca_ip, "address the emulated DCA1000 answers on")->capture_default_str();
  cmd->add_option("--host-ip", o.address.host_ip, "address of the host that receives (where the daemon binds)")->capture_default_str();
  cmd->add_option("--config-port", o.address.config_port, "DCA1000 config port")->capture_default_str();
  cmd->add_option("--data-port", o.address.data_port, "host data port")->capture_default_str();
  cmd->add_option("--fps", o.fps, "frames per second (default: the cfg's frame periodicity); 0 = only --rate-mbps paces");
  cmd->add_option("--rate-mbps", o.rate_mbps, "cap on the payload line rate in Mbit/s (0 = none)");
  cmd->add_option("--loss", o.loss, "probability that a loss burst starts at a datagram")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--burst", o.burst, "datagrams lost per burst")->check(CLI::Range(1, 100000));
  cmd->add_option("--reorder", o.reorder, "probability that a datagram swaps places with the next")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--duplicate", o.duplicate, "probability that a datagram is sent twice")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--seed", o.seed, "random seed of the faults");
  cmd->add_flag("--once", o.once, "stream the capture once instead of looping it");
  cmd->add_option("--pty", o.pty, "also emulate the radar's CLI on a pseudo-terminal, linked at this path (e.g. /tmp/llmaterial-radar); "
                                  "the stream then waits for sensorStart");
  cmd->add_option("--daemon", o.daemon, "start the matching source in this daemon (e.g. http://127.0.0.1:8750), remove it on exit");
  cmd->add_option("--token-file", o.token_file, "the daemon's token, when it has one");
  cmd->add_option("--seconds", o.seconds, "stop after this many seconds (default: on Ctrl-C)");
}

int run_emulate(const emulate_cli& o) {
  std::string cfg_text, what;
  if (!o.cfg.empty()) {
    auto t = pipeline::read_text_file(o.cfg);
    if (!t) return fail_line(t.error());
    cfg_text = *t;
  }
  auto stream = stream_of(o, cfg_text, what);
  if (!stream) return fail_with(stream.error());
  if (cfg_text.empty()) {
    auto t = pipeline::read_text_file(fs::path(LLMATERIAL_CONFIG_DIR) / "iwr6843isk_paper.cfg");
    if (!t) return fail_line(t.error());
    cfg_text = *t;
  }
  auto cfg = pipeline::parse_config(cfg_text, o.cfg.empty() ? "iwr6843isk_paper.cfg" : o.cfg);
  if (!cfg) return fail_with(cfg.error());
  const std::size_t frame_bytes = cfg->derived.bytes_per_frame;
  if (stream->size() < frame_bytes)
    return fail_line(what + ": shorter than one frame of the cfg (" + std::to_string(stream->size()) + " < " + std::to_string(frame_bytes) + " bytes)");

  const std::size_t capture_frames = stream->size() / frame_bytes;
  ingest::dca1000_emulator_options eo;
  eo.address = o.address;
  eo.stream = std::move(*stream);
  eo.frame_bytes = frame_bytes;
  const double fps = o.fps >= 0 ? o.fps : (cfg->frame.periodicity_ms > 0 ? 1000.0 / cfg->frame.periodicity_ms : 10.0);
  eo.frame_period_s = fps > 0 ? 1.0 / fps : 0.0;
  eo.rate_mbps = o.rate_mbps;
  eo.loop = !o.once;
  eo.loss = o.loss;
  eo.loss_burst = static_cast<std::size_t>(o.burst);
  eo.reorder = o.reorder;
  eo.duplicate = o.duplicate;
  eo.seed = static_cast<std::uint32_t>(o.seed);
  eo.wait_for_sensor = !o.pty.empty();
  auto dca = ingest::dca1000_emulator::start(std::move(eo));
  if (!dca) return fail_with(dca.error());
  std::unique_ptr<ingest::radar_emulator> radar;
  if (!o.pty.empty()) {
    ingest::radar_emulator_options ro;
    ro.link_path = o.pty;
    auto* d = dca->get();
    ro.on_sensor_start = [d] { d->sensor(true); };
    ro.on_sensor_stop = [d] { d->sensor(false); };
    auto r = ingest::radar_emulator::start(std::move(ro));
    if (!r) return fail_with(r.error());
    radar = std::move(*r);
  }
  std::printf("emulated DCA1000 at %s:%u streaming %s (%zu frames of %zu bytes, %.3g frames/s%s) to %s:%u\n",
              o.address.dca_ip.c_str(), o.address.config_port, what.c_str(), capture_frames, frame_bytes, fps,
              o.once ? ", once" : ", looped", o.address.host_ip.c_str(), o.address.data_port);
  if (radar) std::printf("emulated radar CLI at %s (%s): the stream starts on sensorStart\n", o.pty.c_str(), radar->device().c_str());

  std::string source_id;
  std::string token;
  if (!o.token_file.empty()) {
    auto t = pipeline::read_text_file(o.token_file);
    if (!t) return fail_line(t.error());
    token = *t;
    while (!token.empty() && (token.back() == '\n' || token.back() == '\r' || token.back() == ' ')) token.pop_back();
  }
  auto call = [&](const std::string& method, const std::string& path, const std::string& body) {
    llm::http_request req;
    req.method = method;
    req.url = o.daemon + path;
    req.body = body;
    req.headers.emplace_back("Content-Type", "application/json");
    if (!token.empty()) req.headers.emplace_back("Authorization", "Bearer " + token);
    req.timeouts.total_s = 30;
    return llm::http_fetch(req);
  };
  if (!o.daemon.empty()) {
    json body = {{"type", "dca1000"}, {"cfg", cfg_text}, {"cfg_name", o.cfg.empty() ? "iwr6843isk_paper.cfg" : fs::path(o.cfg).filename().string()},
                 {"dca_ip", o.address.dca_ip}, {"host_ip", o.address.host_ip}, {"config_port", o.address.config_port},
                 {"data_port", o.address.data_port}};
    if (radar) body["serial_port"] = o.pty;
    auto r = call("POST", "/sources", body.dump());
    if (!r) return fail_line("cannot reach the daemon at " + o.daemon + ": " + r.error().message);
    json j = json::parse(r->body, nullptr, false);
    if (r->status != 201 || !j.is_object() || !j.contains("id"))
      return fail_line("the daemon refused the source (" + std::to_string(r->status) + "): " + r->body.substr(0, 400));
    source_id = j["id"].get<std::string>();
    std::printf("daemon %s: source %s started; open %s/ to watch it\n", o.daemon.c_str(), source_id.c_str(), o.daemon.c_str());
  } else {
    std::printf("start it in a daemon: POST /sources {\"type\": \"dca1000\", \"dca_ip\": \"%s\", \"host_ip\": \"%s\", \"config_port\": %u, "
                "\"data_port\": %u%s, \"cfg\": \"<the .cfg text>\"}\n",
                o.address.dca_ip.c_str(), o.address.host_ip.c_str(), o.address.config_port, o.address.data_port,
                radar ? (", \"serial_port\": \"" + o.pty + "\"").c_str() : "");
  }
  std::fflush(stdout);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const auto end = o.seconds > 0 ? std::chrono::steady_clock::now() + std::chrono::duration<double>(o.seconds)
                                 : std::chrono::steady_clock::time_point::max();
  while (!g_stop && std::chrono::steady_clock::now() < end) std::this_thread::sleep_for(std::chrono::milliseconds(50));

  if (!source_id.empty()) {
    auto r = call("DELETE", "/sources/" + source_id, "");
    if (!r || r->status != 200) std::fprintf(stderr, "llmaterial: warning: could not remove source %s from the daemon\n", source_id.c_str());
  }
  const auto st = (*dca)->stats();
  if (radar) radar->stop();
  (*dca)->stop();
  std::printf("sent %llu datagrams (%llu payload bytes, %llu frames), left out %llu on purpose\n",
              static_cast<unsigned long long>(st.datagrams_sent), static_cast<unsigned long long>(st.payload_bytes),
              static_cast<unsigned long long>(st.frames), static_cast<unsigned long long>(st.dropped));
  return 0;
}

}  // namespace llmaterial::cli
