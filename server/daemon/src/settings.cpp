#include "llmaterial/daemon/settings.hpp"

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

namespace llmaterial::daemon {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

bool is_loopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

}  // namespace

std::vector<std::string> apply_config(const json& j, daemon_settings& s, const std::string& source) {
  std::vector<std::string> problems;
  auto problem = [&](const std::string& m) { problems.push_back(source + ": " + m); };
  if (!j.is_object()) {
    problem("the config must be a JSON object");
    return problems;
  }
  auto integer = [&](const json& v, const std::string& key, long long lo, long long hi, auto& out) {
    if (!v.is_number_integer() || v.get<long long>() < lo || v.get<long long>() > hi) {
      problem(key + " must be an integer " + std::to_string(lo) + ".." + std::to_string(hi) + " (got " + v.dump() + ")");
      return;
    }
    out = static_cast<std::remove_reference_t<decltype(out)>>(v.get<long long>());
  };
  auto seconds = [&](const json& v, const std::string& key, double& out) {
    if (!v.is_number() || !(v.get<double>() > 0) || v.get<double>() > 86400) {
      problem(key + " must be a number of seconds in (0, 86400] (got " + v.dump() + ")");
      return;
    }
    out = v.get<double>();
  };
  auto text = [&](const json& v, const std::string& key, auto& out) {
    if (!v.is_string()) {
      problem(key + " must be a string (got " + v.dump() + ")");
      return;
    }
    out = v.get<std::string>();
  };
  for (const auto& [key, v] : j.items()) {
    if (key == "host") text(v, key, s.host);
    else if (key == "port") integer(v, key, 0, 65535, s.port);
    else if (key == "kb") text(v, key, s.kb);
    else if (key == "data_dir") text(v, key, s.data_dir);
    else if (key == "token_file") text(v, key, s.token_file);
    else if (key == "web_dir") text(v, key, s.web_dir);
    else if (key == "workers") integer(v, key, 0, 256, s.workers);
    else if (key == "io_threads") integer(v, key, 1, 64, s.io_threads);
    else if (key == "body_limit_bytes") integer(v, key, 1024, (1LL << 40), s.body_limit_bytes);
    else if (key == "header_limit_bytes") integer(v, key, 1024, 1 << 20, s.header_limit_bytes);
    else if (key == "max_connections") integer(v, key, 1, 100000, s.max_connections);
    else if (key == "max_jobs") integer(v, key, 1, 100000, s.max_jobs);
    else if (key == "request_timeout_s") seconds(v, key, s.request_timeout_s);
    else if (key == "idle_timeout_s") seconds(v, key, s.idle_timeout_s);
    else if (key == "shutdown_timeout_s") seconds(v, key, s.shutdown_timeout_s);
    else if (key == "llm") {
      if (!v.is_object()) {
        problem("llm must be an object {\"backend\": ..., \"endpoints\": [...]}");
        continue;
      }
      json rest = v;
      if (rest.contains("backend")) {
        const json b = rest["backend"];
        if (!b.is_string() || (b != "builtin" && b != "ollama" && b != "openai")) problem("llm.backend must be builtin, ollama or openai");
        else s.llm_backend = b.get<std::string>();
        rest.erase("backend");
      }
      if (!rest.empty()) {
        auto ls = llm::llm_settings_from_json(rest, "llm");
        if (!ls) problem(ls.error());
        else s.llm = std::move(*ls);
      }
    } else {
      problem("unknown key '" + key + "'");
    }
  }
  return problems;
}

std::vector<std::string> apply_environment(daemon_settings& s) {
  json j = json::object();
  std::vector<std::string> problems;
  auto env = [](const char* name) -> const char* {
    const char* v = std::getenv(name);
    return v && *v ? v : nullptr;
  };
  if (auto v = env("LLMATERIAL_HOST")) j["host"] = v;
  if (auto v = env("LLMATERIAL_KB")) j["kb"] = v;
  if (auto v = env("LLMATERIAL_DATA_DIR")) j["data_dir"] = v;
  if (auto v = env("LLMATERIAL_TOKEN_FILE")) j["token_file"] = v;
  if (auto v = env("LLMATERIAL_WEB_DIR")) j["web_dir"] = v;
  for (auto [name, key] : {std::pair{"LLMATERIAL_PORT", "port"}, std::pair{"LLMATERIAL_WORKERS", "workers"}}) {
    if (auto v = env(name)) {
      char* end = nullptr;
      const long long n = std::strtoll(v, &end, 10);
      if (!end || *end != '\0') problems.push_back(std::string(name) + " must be an integer (got '" + v + "')");
      else j[key] = n;
    }
  }
  auto more = apply_config(j, s, "environment");
  problems.insert(problems.end(), more.begin(), more.end());
  return problems;
}

std::vector<std::string> finalize(daemon_settings& s) {
  std::vector<std::string> problems;
  if (s.data_dir.empty()) {
    if (const char* x = std::getenv("XDG_DATA_HOME"); x && *x) s.data_dir = fs::path(x) / "llmaterial";
    else if (const char* h = std::getenv("HOME"); h && *h) s.data_dir = fs::path(h) / ".local" / "share" / "llmaterial";
    else problems.push_back("no data directory: give --data-dir (HOME and XDG_DATA_HOME are unset)");
  }
  if (s.kb.empty() && !s.data_dir.empty()) s.kb = s.data_dir / "kb.sqlite";
  if (s.workers == 0) s.workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (!s.token_file.empty()) {
    std::ifstream in(s.token_file, std::ios::binary);
    std::ostringstream os;
    if (in) os << in.rdbuf();
    std::string t = os.str();
    while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ')) t.pop_back();
    if (!in) problems.push_back("cannot read the token file " + s.token_file.string());
    else if (t.size() < 16) problems.push_back("the token in " + s.token_file.string() + " is shorter than 16 characters");
    else s.token = t;
  }
  if (!is_loopback(s.host) && s.token.empty())
    problems.push_back("refusing to listen on " + s.host + " without a token: give --token-file FILE (or bind 127.0.0.1)");
  if (s.llm_backend != "builtin") {
    std::erase_if(s.llm.endpoints, [&](const llm::llm_endpoint& e) { return e.kind != s.llm_backend; });
    if (s.llm.endpoints.empty()) problems.push_back("llm backend " + s.llm_backend + " has no endpoint");
  }
  return problems;
}

}  // namespace llmaterial::daemon
