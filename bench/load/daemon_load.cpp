// Load test of `llmaterial serve`, end to end as a user runs it (docs/performance.md):
//   1. the in-process time of analyze + identify (built-in reasoner, RAG) on a demo capture,
//   2. the same request as POST /identify to the real daemon (a child process), one client,
//   3. 16 concurrent clients: throughput against one client's, p50/p99,
//   4. the daemon's resident memory before and after 1000 idle WebSocket clients (measured first, on
//      the fresh daemon, so that the heap the load phases leave behind does not hide their cost).
// Usage: daemon_load --cli build/server/cli/llmaterial [--requests N] [--clients C] [--ws W]
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numeric>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "llmaterial/daemon/server.hpp"

#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/identify.hpp"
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
  const double idx = p * (v.size() - 1);
  const auto lo = static_cast<std::size_t>(idx);
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (idx - lo);
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

long rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

struct form {
  std::string boundary = "----llmaterialLoadBoundary";
  std::string body;
  void file(const std::string& name, const std::string& filename, const std::string& data) {
    body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + name + "\"; filename=\"" + filename +
            "\"\r\nContent-Type: application/octet-stream\r\n\r\n" + data + "\r\n";
  }
  void field(const std::string& name, const std::string& value) {
    body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + name + "\"\r\n\r\n" + value + "\r\n";
  }
  std::string done() const { return body + "--" + boundary + "--\r\n"; }
};

llm::http_response post(const std::string& url, const std::string& body, const std::string& content_type) {
  llm::http_request req;
  req.method = "POST";
  req.url = url;
  req.body = body;
  req.headers = {{"Content-Type", content_type}};
  req.timeouts.total_s = 300;
  auto r = llm::http_fetch(req);
  if (!r) throw std::runtime_error(url + ": " + r.error().message);
  return *r;
}

}  // namespace

int main(int argc, char** argv) {
  std::string cli;
  int requests = 30, clients = 16, ws_clients = 1000;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--cli") cli = argv[i + 1];
    else if (a == "--requests") requests = std::stoi(argv[i + 1]);
    else if (a == "--clients") clients = std::stoi(argv[i + 1]);
    else if (a == "--ws") ws_clients = std::stoi(argv[i + 1]);
  }
  // The in-process side runs with the allocator settings the daemon uses, so that the difference
  // measured is what HTTP adds and not how memory is mapped.
  daemon::tune_allocator_for_reuse();
  if (cli.empty()) {
    std::cerr << "usage: daemon_load --cli PATH/llmaterial [--requests N] [--clients C] [--ws W]\n";
    return 2;
  }
  rlimit nofile{};
  getrlimit(RLIMIT_NOFILE, &nofile);
  nofile.rlim_cur = nofile.rlim_max;
  setrlimit(RLIMIT_NOFILE, &nofile);

  char tmpl[] = "/tmp/llmaterial-load-XXXXXX";
  const fs::path dir = mkdtemp(tmpl);
  std::cerr << "load: simulating the demo dataset in " << dir << " ...\n";
  auto demo = sim::prepare_demo(dir / "demo", "paper");
  if (!demo) {
    std::cerr << demo.error().text() << "\n";
    return 1;
  }
  const auto& obj = demo->summary.captures.front();  // the first object of the paper preset
  const std::string capture = read_file(dir / "demo" / obj.capture);
  const std::string background = read_file(demo->background_path);
  const std::string geometry = read_file(dir / "demo" / obj.geometry);

  // 1. In-process: the same calls the daemon's worker makes (analyze with maps, retrieval, reasoning).
  std::vector<double> inproc;
  {
    auto kb = pipeline::open_knowledge_base(dir / "inproc-kb.sqlite", rag::make_builtin_embedder());
    if (!kb) return 1;
    pipeline::capture_data cap{{reinterpret_cast<const std::byte*>(capture.data()),
                                reinterpret_cast<const std::byte*>(capture.data()) + capture.size()}, "capture.bin", {}};
    pipeline::capture_data bg{{reinterpret_cast<const std::byte*>(background.data()),
                               reinterpret_cast<const std::byte*>(background.data()) + background.size()}, "background.bin", {}};
    auto g = pipeline::geometry_from_json(json::parse(geometry));
    const auto reason = pipeline::builtin_reasoner();
    for (int i = 0; i < requests + 3; ++i) {
      const auto t0 = clk::now();
      auto cfg = pipeline::parse_config(dsp::paper_radar_cfg_text(), "paper.cfg");
      pipeline::analyze_options ao;
      ao.background = &bg;
      ao.calibration = demo->calibration;
      ao.geometry = *g;
      ao.maps = true;
      auto a = pipeline::analyze(*cfg, cap, ao);
      if (!a) return 1;
      auto r = pipeline::identify(*a, &*kb, {}, reason);
      if (!r) return 1;
      json out = pipeline::analysis_to_json(*a);
      out["identification"] = pipeline::identification_to_json(*r);
      (void)out.dump();
      if (i >= 3) inproc.push_back(ms(clk::now() - t0));  // 3 warm-up runs (FFTW plans, caches)
    }
  }

  // 2. The daemon as a child process.
  int out_pipe[2];
  if (pipe(out_pipe) != 0) return 1;
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out_pipe[1], STDOUT_FILENO);
    close(out_pipe[0]);
    const std::string data = (dir / "daemon").string();
    execl(cli.c_str(), cli.c_str(), "serve", "--port", "0", "--data-dir", data.c_str(), "--workers", "2", nullptr);
    _exit(127);
  }
  close(out_pipe[1]);
  std::string url;
  {
    FILE* f = fdopen(out_pipe[0], "r");
    char line[512];
    while (fgets(line, sizeof line, f)) {
      const std::string l = line;
      if (l.rfind("listening on ", 0) == 0) {
        url = l.substr(13);
        while (!url.empty() && (url.back() == '\n' || url.back() == '\r')) url.pop_back();
        break;
      }
    }
  }
  if (url.empty()) {
    std::cerr << "the daemon did not start\n";
    return 1;
  }
  std::cerr << "load: daemon at " << url << " (pid " << pid << ")\n";
  int status_code = 0;
  try {
    form cal;
    cal.file("capture", "sphere.bin", read_file(dir / "demo" / "calibration" / "sphere.bin"));
    cal.file("background", "background.bin", background);
    cal.field("sphere_diameter_m", "0.063");
    auto c = post(url + "/calibrations", cal.done(), "multipart/form-data; boundary=" + cal.boundary);
    const long long cal_id = json::parse(c.body)["id"];
    llm::http_request put;
    put.method = "PUT";
    put.url = url + "/calibrations/active";
    put.body = json{{"id", cal_id}}.dump();
    (void)llm::http_fetch(put);

    // 2a. Idle WebSocket clients, on the fresh daemon (before the load phases fill its heap).
    const long rss_before = rss_kib(pid);
    net::io_context io;
    std::vector<std::unique_ptr<beast::websocket::stream<net::ip::tcp::socket>>> sockets;
    const auto colon = url.rfind(':');
    const unsigned short port = static_cast<unsigned short>(std::stoi(url.substr(colon + 1)));
    int ws_failed = 0;
    for (int i = 0; i < ws_clients; ++i) {
      auto ws = std::make_unique<beast::websocket::stream<net::ip::tcp::socket>>(io);
      boost::system::error_code ec;
      ws->next_layer().connect({net::ip::make_address("127.0.0.1"), port}, ec);
      if (!ec) ws->handshake("127.0.0.1", "/ws", ec);
      if (ec) {
        ++ws_failed;
        continue;
      }
      sockets.push_back(std::move(ws));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    const long rss_after = rss_kib(pid);

    for (auto& w : sockets) {
      boost::system::error_code ec;
      w->next_layer().close(ec);
    }
    const int ws_open = static_cast<int>(sockets.size());
    sockets.clear();

    form f;
    f.file("capture", "capture.bin", capture);
    f.file("background", "background.bin", background);
    f.field("geometry", geometry);
    const std::string body = f.done(), ct = "multipart/form-data; boundary=" + f.boundary;
    std::string material;
    std::vector<double> single;
    for (int i = 0; i < requests + 3; ++i) {
      const auto t0 = clk::now();
      auto r = post(url + "/identify", body, ct);
      const double t = ms(clk::now() - t0);
      if (r.status != 200) throw std::runtime_error("POST /identify: " + std::to_string(r.status) + " " + r.body.substr(0, 300));
      if (i == 0) material = json::parse(r.body)["identification"]["material"];
      if (i >= 3) single.push_back(t);
    }
    const auto s0 = clk::now();
    const double single_s = std::accumulate(single.begin(), single.end(), 0.0) / 1000.0;
    const double single_rps = single.size() / single_s;

    // 3. Concurrent clients.
    std::vector<std::vector<double>> lat(clients);
    std::atomic<int> failures{0};
    const auto c0 = clk::now();
    {
      std::vector<std::thread> threads;
      for (int k = 0; k < clients; ++k) {
        threads.emplace_back([&, k] {
          for (int i = 0; i < std::max(2, requests / 2); ++i) {
            const auto t0 = clk::now();
            try {
              auto r = post(url + "/identify", body, ct);
              if (r.status != 200) ++failures;
            } catch (...) {
              ++failures;
            }
            lat[k].push_back(ms(clk::now() - t0));
          }
        });
      }
      for (auto& t : threads) t.join();
    }
    const double conc_s = ms(clk::now() - c0) / 1000.0;
    std::vector<double> all;
    for (const auto& v : lat) all.insert(all.end(), v.begin(), v.end());
    const double conc_rps = all.size() / conc_s;
    (void)s0;

    const double in_p50 = percentile(inproc, 0.5), http_p50 = percentile(single, 0.5);
    json report{{"object", obj.name},
                {"material", material},
                {"in_process_ms", {{"p50", in_p50}, {"p99", percentile(inproc, 0.99)}}},
                {"http_one_client_ms", {{"p50", http_p50}, {"p99", percentile(single, 0.99)}}},
                {"http_overhead_ms_p50", http_p50 - in_p50},
                {"one_client_rps", single_rps},
                {"concurrent", {{"clients", clients}, {"rps", conc_rps}, {"p50_ms", percentile(all, 0.5)},
                                {"p99_ms", percentile(all, 0.99)}, {"failures", failures.load()},
                                {"speedup_vs_one_client", conc_rps / single_rps}}},
                {"websocket", {{"clients", ws_open}, {"failed", ws_failed},
                               {"rss_before_mib", rss_before / 1024.0}, {"rss_after_mib", rss_after / 1024.0},
                               {"cost_mib", (rss_after - rss_before) / 1024.0}}}};
    std::cout << report.dump(2) << "\n";
  } catch (const std::exception& e) {
    std::cerr << "load: " << e.what() << "\n";
    status_code = 1;
  }
  kill(pid, SIGTERM);
  int st = 0;
  waitpid(pid, &st, 0);
  std::error_code ec;
  fs::remove_all(dir, ec);
  return status_code;
}
