// The live path's benchmarks (docs/performance.md "Live path"), as a user runs it:
//   1. ingest: the emulated DCA1000 streams the paper profile's frames at line rate (≥ 700 Mbit/s
//      of payload, no frame pacing) over loopback into a DCA1000 source (frames counted, no DSP);
//      once with the receive buffer the docs recommend (32 MiB) and once with the kernel's
//      default cap (SO_RCVBUF, net.core.rmem_max) — kernel drops and loss for each, and whether
//      every lost datagram is one the kernel dropped (nothing delivered is lost);
//   2. latency: a real `llmaterial serve` (child process), a DCA1000 source in it fed by the
//      emulator at 10 frames/s with a simulated object; per frame, from the moment the datagram
//      completing it left the emulator to the moment its `parameters` message arrived on a
//      WebSocket client — p50/p99/max — and the daemon's own counters.
// Usage: live_bench --cli build/server/cli/llmaterial [--seconds 10] [--rate-mbps 750] [--latency-seconds 30]
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/resource.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "llmaterial/ingest/dca1000_emulator.hpp"
#include "llmaterial/ingest/live_source.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/sim/demo_dataset.hpp"

namespace fs = std::filesystem;
namespace net = boost::asio;
namespace beast = boost::beast;
using nlohmann::json;
using namespace llmaterial;
using clk = std::chrono::steady_clock;

namespace {

double ms(clk::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double idx = p * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(idx);
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (idx - static_cast<double>(lo));
}

std::uint16_t free_port(int type) {
  const int fd = ::socket(AF_INET, type, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

struct args {
  std::string cli;
  double seconds = 10, rate_mbps = 750, latency_seconds = 30;
};

void ingest_run(const std::vector<std::byte>& stream, std::size_t frame_bytes, const args& a, int rcvbuf, const char* label) {
  ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_port(SOCK_DGRAM), free_port(SOCK_DGRAM)};
  ingest::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = stream;
  eo.frame_bytes = frame_bytes;
  eo.frame_period_s = 0;  // line rate only
  eo.rate_mbps = a.rate_mbps;
  auto emu = ingest::dca1000_emulator::start(eo);
  if (!emu) {
    std::fprintf(stderr, "emulator: %s\n", emu.error().text().c_str());
    std::exit(1);
  }
  ingest::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = frame_bytes;
  so.receiver.receive_buffer_bytes = rcvbuf;
  so.stop_grace = std::chrono::milliseconds(300);
  std::atomic<std::uint64_t> frames{0};
  auto src = ingest::start_dca1000_source(so, [&](const ingest::source_frame&) { ++frames; });
  while (src->status().state != ingest::source_state::streaming && src->status().state != ingest::source_state::error)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const auto t0 = clk::now();
  const auto before = src->status().counters;
  rusage r0{};
  getrusage(RUSAGE_SELF, &r0);
  std::this_thread::sleep_for(std::chrono::duration<double>(a.seconds));
  const auto mid = src->status().counters;
  const double secs = std::chrono::duration<double>(clk::now() - t0).count();
  rusage r1{};
  getrusage(RUSAGE_SELF, &r1);
  src->stop();
  src->join();
  const auto st = src->status();
  const auto es = (*emu)->stats();
  (*emu)->stop();
  const double mbps = 8.0 * static_cast<double>(mid.bytes - before.bytes) / secs / 1e6;
  const double cpu = (r1.ru_utime.tv_sec - r0.ru_utime.tv_sec + r1.ru_stime.tv_sec - r0.ru_stime.tv_sec) +
                     1e-6 * (r1.ru_utime.tv_usec - r0.ru_utime.tv_usec + r1.ru_stime.tv_usec - r0.ru_stime.tv_usec);
  const auto& c = st.counters;
  std::printf("ingest %-22s buffer granted %6d KiB: %.0f Mbit/s of payload received over %.1f s (%.0f frames/s of %zu B), "
              "sent %llu datagrams, received %llu, kernel drops %llu, lost %llu packets / %llu bytes, frames with loss %llu of %llu, "
              "invalid %llu, duplicates %llu; lost = kernel drops: %s; process CPU %.2f cores\n",
              label, st.receive_buffer_bytes / 2 / 1024, mbps, secs, static_cast<double>(mid.frames - before.frames) / secs, frame_bytes,
              static_cast<unsigned long long>(es.datagrams_sent), static_cast<unsigned long long>(c.packets),
              static_cast<unsigned long long>(c.kernel_drops), static_cast<unsigned long long>(c.lost_packets),
              static_cast<unsigned long long>(c.lost_bytes), static_cast<unsigned long long>(c.frames_with_loss),
              static_cast<unsigned long long>(c.frames), static_cast<unsigned long long>(c.invalid),
              static_cast<unsigned long long>(c.duplicates),
              // Every datagram the kernel delivered was placed: the only losses are its drops (and
              // the tail the stop may cut, at most one frame's datagrams).
              c.lost_packets <= c.kernel_drops + (frame_bytes + 1455) / 1456 ? "yes" : "NO", cpu / secs);
  for (const auto& w : st.warnings) std::printf("  warning: %s\n", w.c_str());
}

llm::http_response fetch(const std::string& method, const std::string& url, const std::string& body = {}) {
  llm::http_request req;
  req.method = method;
  req.url = url;
  req.body = body;
  req.headers.emplace_back("Content-Type", "application/json");
  req.timeouts.total_s = 30;
  auto r = llm::http_fetch(req);
  if (!r) {
    std::fprintf(stderr, "%s %s: %s\n", method.c_str(), url.c_str(), r.error().message.c_str());
    std::exit(1);
  }
  return *r;
}

void latency_run(const args& a) {
  char tmpl[] = "/tmp/llmaterial-live-bench-XXXXXX";
  const fs::path dir = mkdtemp(tmpl);
  auto demo = sim::prepare_demo(dir / "demo", "paper");
  if (!demo) {
    std::fprintf(stderr, "demo: %s\n", demo.error().text().c_str());
    std::exit(1);
  }
  const auto& obj = demo->summary.captures.front();
  auto bytes = pipeline::capture_stream_bytes(*pipeline::read_capture(demo->summary.dir / obj.capture));
  const std::string cfg_text = *pipeline::read_text_file(demo->cfg_path);
  const std::uint16_t port = free_port(SOCK_STREAM);
  const pid_t child = fork();
  if (child == 0) {
    const std::string p = std::to_string(port), data = (dir / "data").string(), kb = (dir / "kb.sqlite").string();
    execl(a.cli.c_str(), a.cli.c_str(), "serve", "--port", p.c_str(), "--data-dir", data.c_str(), "--kb", kb.c_str(), "--workers", "2",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  const std::string base = "http://127.0.0.1:" + std::to_string(port);
  for (int i = 0; i < 200; ++i) {
    llm::http_request req;
    req.url = base + "/healthz";
    req.timeouts.total_s = 1;
    if (auto r = llm::http_fetch(req); r && r->status == 200) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  std::mutex mu;
  std::map<std::uint64_t, clk::time_point> sent;
  ingest::dca1000_address addr{"127.0.0.2", "127.0.0.1", free_port(SOCK_DGRAM), free_port(SOCK_DGRAM)};
  ingest::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = *bytes;
  eo.frame_bytes = demo->cfg.derived.bytes_per_frame;
  eo.frame_period_s = demo->cfg.frame.periodicity_ms / 1000.0;
  eo.on_frame_sent = [&](std::uint64_t f, clk::time_point t) {
    std::lock_guard lk(mu);
    sent[f] = t;
  };
  auto emu = ingest::dca1000_emulator::start(eo);
  if (!emu) {
    std::fprintf(stderr, "emulator: %s\n", emu.error().text().c_str());
    std::exit(1);
  }
  net::io_context io;
  beast::websocket::stream<net::ip::tcp::socket> ws(io);
  ws.next_layer().connect({net::ip::make_address("127.0.0.1"), port});
  timeval tv{5, 0};
  setsockopt(ws.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ws.handshake("127.0.0.1", "/ws");
  ws.write(net::buffer(std::string(R"({"type": "subscribe", "topics": ["parameters"]})")));
  json body = {{"type", "dca1000"}, {"cfg", cfg_text}, {"dca_ip", addr.dca_ip}, {"host_ip", addr.host_ip},
               {"config_port", addr.config_port}, {"data_port", addr.data_port}, {"stop_grace_ms", 300}};
  const auto created = fetch("POST", base + "/sources", body.dump());
  const std::string id = json::parse(created.body).value("id", "");
  std::vector<double> latency;
  const auto end = clk::now() + std::chrono::duration<double>(a.latency_seconds);
  while (clk::now() < end) {
    beast::flat_buffer buf;
    boost::system::error_code ec;
    ws.read(buf, ec);
    const auto now = clk::now();
    if (ec) break;
    json m = json::parse(beast::buffers_to_string(buf.data()), nullptr, false);
    if (!m.is_object() || m.value("source", "") != id) continue;
    std::lock_guard lk(mu);
    auto it = sent.find(m["frame"].get<std::uint64_t>());
    if (it != sent.end()) latency.push_back(ms(now - it->second));
  }
  const json st = json::parse(fetch("GET", base + "/sources/" + id).body);
  fetch("DELETE", base + "/sources/" + id);
  (*emu)->stop();
  kill(child, SIGTERM);
  int status = 0;
  waitpid(child, &status, 0);
  const double period_ms = demo->cfg.frame.periodicity_ms;
  std::printf("latency (paper profile, %.0f frames/s, %zu B frames, object %s): %zu frames, frame sent → parameters on /ws: "
              "p50 %.2f ms, p99 %.2f ms, max %.2f ms (frame period %.0f ms: p99 %s one period); daemon's own: latency p50 %.2f / p99 %.2f ms, "
              "dsp_ms_p50 %.3f ms, fps %.2f, frames analysed %llu, skipped %llu, lost packets %llu\n",
              1000.0 / period_ms, static_cast<std::size_t>(demo->cfg.derived.bytes_per_frame), obj.name.c_str(), latency.size(),
              percentile(latency, 0.5), percentile(latency, 0.99), latency.empty() ? 0.0 : *std::max_element(latency.begin(), latency.end()),
              period_ms, percentile(latency, 0.99) < period_ms ? "below" : "NOT below",
              st["counters"]["latency_ms_p50"].get<double>(), st["counters"]["latency_ms_p99"].get<double>(),
              st["counters"]["dsp_ms_p50"].get<double>(), st["counters"]["fps"].get<double>(),
              static_cast<unsigned long long>(st["counters"]["frames_analyzed"].get<std::uint64_t>()),
              static_cast<unsigned long long>(st["counters"]["frames_skipped"].get<std::uint64_t>()),
              static_cast<unsigned long long>(st["counters"]["lost_packets"].get<std::uint64_t>()));
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace

int main(int argc, char** argv) {
  args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (k == "--cli") a.cli = next();
    else if (k == "--seconds") a.seconds = std::stod(next());
    else if (k == "--rate-mbps") a.rate_mbps = std::stod(next());
    else if (k == "--latency-seconds") a.latency_seconds = std::stod(next());
    else {
      std::fprintf(stderr, "usage: live_bench --cli PATH [--seconds S] [--rate-mbps R] [--latency-seconds S]\n");
      return 2;
    }
  }
  // The paper profile's frame: 256 samples × 96 chirps × 4 RX × 4 bytes.
  const std::size_t frame_bytes = 393216;
  std::vector<std::byte> stream(frame_bytes * 8);
  for (std::size_t i = 0; i < stream.size(); ++i) stream[i] = static_cast<std::byte>((i * 2654435761u) >> 13);
  std::printf("net.core.rmem_max = %ld\n", ingest::read_rmem_max());
  ingest_run(stream, frame_bytes, a, 32 << 20, "(32 MiB asked)");
  ingest_run(stream, frame_bytes, a, 0, "(kernel default)");
  if (!a.cli.empty()) latency_run(a);
  return 0;
}
