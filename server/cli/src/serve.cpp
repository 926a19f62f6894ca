// `llmaterial serve`: the daemon. Settings: the config file, then LLMATERIAL_* environment
// variables, then the command line (daemon/settings.hpp); an invalid config is refused with one
// line per problem.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include <spdlog/spdlog.h>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/daemon/server.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/sim/demo_dataset.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;

void add_serve_options(CLI::App* cmd, serve_cli& o) {
  cmd->add_option("--config", o.config, "daemon config JSON (see config/llmaterial.json and docs/configuration.md)");
  cmd->add_option("--host", o.host, "address to bind (default 127.0.0.1; any other needs --token-file)");
  cmd->add_option("--port", o.port, "port (default 8750; 0 = any free port)")->check(CLI::Range(0, 65535));
  cmd->add_option("--kb", o.kb, "knowledge-base SQLite file (default DATA_DIR/kb.sqlite)")->check(non_empty());
  cmd->add_option("--data-dir", o.data_dir, "history, calibrations and demo data (default ~/.local/share/llmaterial)");
  cmd->add_option("--token-file", o.token_file, "file holding the API token (required off loopback)");
  cmd->add_option("--workers", o.workers, "DSP worker threads (default: one per core)")->check(CLI::Range(1, 256));
  cmd->add_flag("--demo", o.demo, "simulate the paper's objects into DATA_DIR/demo and make their calibration active");
  add_llm_options(cmd, o.llm);
}

namespace {

// The demo: a simulated dataset in DATA_DIR/demo, its calibration stored and made active over
// HTTP-independent code (the same pipeline calls the API makes).
tl::expected<std::string, std::string> prepare_serve_demo(const fs::path& data_dir) {
  const fs::path dir = data_dir / "demo";
  std::error_code ec;
  if (!fs::exists(dir / "calibration.json", ec)) {
    auto d = sim::prepare_demo(dir, "paper");
    if (!d) return tl::unexpected(d.error().text());
  }
  return dir.string();
}

}  // namespace

int run_serve(serve_cli o) {
  daemon::daemon_settings s;
  std::vector<std::string> problems;
  if (!o.config.empty()) {
    auto text = pipeline::read_text_file(o.config);
    if (!text) return fail_line(text.error());
    const auto j = nlohmann::json::parse(*text, nullptr, false);
    if (j.is_discarded()) return fail_line(o.config + ": not valid JSON");
    problems = daemon::apply_config(j, s, o.config);
  }
  auto env = daemon::apply_environment(s);
  problems.insert(problems.end(), env.begin(), env.end());
  if (!o.host.empty()) s.host = o.host;
  if (o.port >= 0) s.port = o.port;
  if (!o.kb.empty()) s.kb = o.kb;
  if (!o.data_dir.empty()) s.data_dir = o.data_dir;
  if (!o.token_file.empty()) s.token_file = o.token_file;
  if (o.workers > 0) s.workers = o.workers;
  s.demo = o.demo;
  if (o.llm.llm_given || o.llm.endpoint_given) {
    if (auto c = load_llm_config(o.llm); !c) problems.push_back(c.error());
    s.llm_backend = o.llm.llm;
    s.llm = to_llm_settings(o.llm);
  }
  auto fin = daemon::finalize(s);
  problems.insert(problems.end(), fin.begin(), fin.end());
  if (!problems.empty()) {
    for (const auto& p : problems) std::cerr << "llmaterial: error: " << p << "\n";
    return 2;
  }
  std::string demo_dir;
  if (o.demo) {
    std::cerr << "serve: preparing the demo dataset in " << (s.data_dir / "demo").string() << " ...\n";
    auto d = prepare_serve_demo(s.data_dir);
    if (!d) return fail_line("demo: " + d.error());
    demo_dir = *d;
  }
  auto srv = daemon::server::start(s);
  if (!srv) return fail_with(srv.error());
  if (o.demo) {
    auto cal = pipeline::read_calibration(fs::path(demo_dir) / "calibration.json");
    if (!cal) return fail_with(cal.error());
    if (auto r = (*srv)->import_calibration(*cal, "demo sphere (63 mm)", true); !r) return fail_with(r.error());
  }
  const std::string url = "http://" + s.host + ":" + std::to_string((*srv)->port());
  std::printf("listening on %s\n", url.c_str());
  if (o.demo) {
    std::printf("demo: captures in %s/objects/*/capture.bin (geometry.json beside each), background %s/background.bin; try\n"
                "  curl -s -F capture=@%s/objects/glass_cup/capture.bin -F background=@%s/background.bin -F geometry=\"$(cat %s/objects/glass_cup/geometry.json)\" %s/identify\n",
                demo_dir.c_str(), demo_dir.c_str(), demo_dir.c_str(), demo_dir.c_str(), demo_dir.c_str(), url.c_str());
  }
  std::fflush(stdout);
  (*srv)->run_until_signal();
  return 0;
}

}  // namespace llmaterial::cli
