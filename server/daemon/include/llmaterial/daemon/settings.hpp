#pragma once
/// The daemon's settings: the config file (config/llmaterial.json is the documented example),
/// then environment overrides (LLMATERIAL_HOST, LLMATERIAL_PORT, LLMATERIAL_KB, LLMATERIAL_DATA_DIR,
/// LLMATERIAL_TOKEN_FILE, LLMATERIAL_WORKERS, LLMATERIAL_WEB_DIR), then the command line. docs/configuration.md lists
/// every key.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "llmaterial/llm/llm.hpp"

namespace llmaterial::daemon {

struct daemon_settings {
  std::string host = "127.0.0.1";
  int port = 8750;                          ///< 0 = an ephemeral port (tests)
  std::filesystem::path kb;                 ///< knowledge base; empty = <data_dir>/kb.sqlite
  std::filesystem::path data_dir;           ///< daemon.sqlite, demo data; empty = $XDG_DATA_HOME/llmaterial or ~/.local/share/llmaterial
  std::filesystem::path token_file;         ///< required unless host is a loopback address
  std::string token;                        ///< read from token_file at start (never logged)
  int workers = 0;                          ///< DSP worker threads; 0 = one per core
  int io_threads = 2;
  std::size_t body_limit_bytes = std::size_t{256} << 20;  ///< 413 beyond
  std::size_t header_limit_bytes = 16 * 1024;
  int max_connections = 2048;               ///< HTTP and WebSocket connections together
  double request_timeout_s = 60;            ///< reading one request (headers + body)
  double idle_timeout_s = 30;               ///< keep-alive connection with no request
  int max_jobs = 32;                        ///< queued + running; 503 with Retry-After beyond
  double shutdown_timeout_s = 20;           ///< SIGTERM: how long running jobs may finish
  std::filesystem::path web_dir;            ///< static files; empty = the built-in default
  std::string llm_backend = "builtin";      ///< builtin | ollama | openai
  llm::llm_settings llm;                    ///< endpoints for ollama/openai
  bool demo = false;                        ///< prepare a demo calibration and captures at start
};

/// Reads the config object {"host", "port", "kb", "data_dir", "token_file", "workers", "io_threads",
/// "body_limit_bytes", "header_limit_bytes", "max_connections", "request_timeout_s",
/// "idle_timeout_s", "max_jobs", "shutdown_timeout_s", "web_dir", "llm": {"backend", "endpoints",
/// ...}} into `s`. Unknown keys and wrong types are problems, one line each ("port must be an
/// integer 0..65535"); all are collected, none stops the reading of the others.
std::vector<std::string> apply_config(const nlohmann::json& j, daemon_settings& s, const std::string& source);
/// Applies the LLMATERIAL_* environment overrides; returns problems like apply_config.
std::vector<std::string> apply_environment(daemon_settings& s);
/// Final checks and derived values: default data_dir and kb, the token read from token_file, a
/// token required for a non-loopback host. Returns problems (empty = ready to start).
std::vector<std::string> finalize(daemon_settings& s);

}  // namespace llmaterial::daemon
