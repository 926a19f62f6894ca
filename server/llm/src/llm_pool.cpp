// Endpoint health bookkeeping: a failed endpoint is skipped for a while, then health-checked
// (GET /api/tags or /v1/models) before it gets work again — a circuit breaker per endpoint, so a
// cluster with one dead node does not make every request wait for its connect timeout.
#include <algorithm>
#include <cmath>

#include "llm_internal.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

endpoint_pool::endpoint_pool(std::function<tl::expected<void, llm_error>(const llm_endpoint&)> probe)
    : probe_(probe ? std::move(probe) : [](const llm_endpoint& e) { return check_health(e); }) {}

std::string endpoint_pool::key(const llm_endpoint& e) { return e.kind + "|" + e.base_url + "|" + e.model; }

std::vector<llm_endpoint> endpoint_pool::order(const std::vector<llm_endpoint>& endpoints, double unhealthy_for_s,
                                               std::vector<std::string>* skipped) {
  std::vector<llm_endpoint> healthy, recovering;
  std::vector<llm_endpoint> to_probe;
  {
    std::lock_guard lock(mu_);
    const auto now = clock::now();
    for (const auto& e : endpoints) {
      const auto it = std::find_if(states_.begin(), states_.end(), [&](const auto& s) { return s.first == key(e); });
      if (it == states_.end() || !it->second.failed) {
        healthy.push_back(e);
      } else if (now < it->second.until) {
        if (skipped) {
          const double left = std::chrono::duration<double>(it->second.until - now).count();
          skipped->push_back(describe(e) + ": skipped, unhealthy for another " +
                             detail::seconds_text(std::ceil(left)) + " after: " + it->second.why);
        }
      } else {
        to_probe.push_back(e);
      }
    }
  }
  // Probes do network I/O, so they run without the lock; two threads may probe the same endpoint
  // at once, which is harmless.
  for (const auto& e : to_probe) {
    if (auto ok = probe_(e)) {
      mark_ok(e);
      recovering.push_back(e);
    } else {
      mark_failed(e, "health check failed: " + ok.error().message, unhealthy_for_s);
      if (skipped) skipped->push_back(describe(e) + ": skipped, health check failed: " + ok.error().message);
    }
  }
  healthy.insert(healthy.end(), recovering.begin(), recovering.end());
  return healthy;
}

void endpoint_pool::mark_failed(const llm_endpoint& e, const std::string& why, double unhealthy_for_s) {
  std::lock_guard lock(mu_);
  const auto k = key(e);
  auto it = std::find_if(states_.begin(), states_.end(), [&](const auto& s) { return s.first == k; });
  if (it == states_.end()) {
    states_.emplace_back(k, state{});
    it = std::prev(states_.end());
  }
  it->second.failed = true;
  it->second.why = why;
  it->second.until = clock::now() + std::chrono::duration_cast<clock::duration>(
                                        std::chrono::duration<double>(std::max(0.0, unhealthy_for_s)));
}

void endpoint_pool::mark_ok(const llm_endpoint& e) {
  std::lock_guard lock(mu_);
  const auto k = key(e);
  states_.erase(std::remove_if(states_.begin(), states_.end(), [&](const auto& s) { return s.first == k; }),
                states_.end());
}

bool endpoint_pool::healthy(const llm_endpoint& e) const {
  std::lock_guard lock(mu_);
  const auto k = key(e);
  const auto it = std::find_if(states_.begin(), states_.end(), [&](const auto& s) { return s.first == k; });
  return it == states_.end() || !it->second.failed;
}

void endpoint_pool::reset() {
  std::lock_guard lock(mu_);
  states_.clear();
}

endpoint_pool& global_llm_pool() {
  static endpoint_pool pool;
  return pool;
}

}  // namespace llmaterial::llm

namespace llmaterial::llm {

namespace {

using nlohmann::json;

tl::expected<void, std::string> read_endpoint(const json& j, const std::string& where, llm_endpoint& e) {
  if (!j.is_object()) return tl::unexpected(where + " must be an object");
  static const char* known[] = {"kind", "base_url", "url", "model", "api_key", "connect_timeout_s",
                                "first_token_timeout_s", "idle_timeout_s", "total_timeout_s", "num_ctx",
                                "keep_alive", "think"};
  for (const auto& [k, v] : j.items())
    if (std::none_of(std::begin(known), std::end(known), [&](const char* n) { return k == n; }))
      return tl::unexpected("unknown key '" + k + "' in " + where);
  const auto str = [&](const char* k, std::string& out, bool required) -> tl::expected<void, std::string> {
    const auto it = j.find(k);
    if (it == j.end()) {
      if (required) return tl::unexpected(where + "." + k + " is required");
      return {};
    }
    if (!it->is_string()) return tl::unexpected(where + "." + k + " must be a string");
    out = it->get<std::string>();
    return {};
  };
  const auto secs = [&](const char* k, double& out) -> tl::expected<void, std::string> {
    const auto it = j.find(k);
    if (it == j.end()) return {};
    if (!it->is_number() || !(it->get<double>() > 0))
      return tl::unexpected(where + "." + k + " must be a positive number of seconds");
    out = it->get<double>();
    return {};
  };
  if (auto r = str("kind", e.kind, true); !r) return r;
  if (e.kind != "ollama" && e.kind != "openai")
    return tl::unexpected(where + ".kind '" + e.kind + "' is not ollama or openai");
  if (j.contains("url") && !j.contains("base_url")) {
    if (auto r = str("url", e.base_url, true); !r) return r;
  } else if (auto r = str("base_url", e.base_url, true); !r) {
    return r;
  }
  if (auto u = parse_http_url(e.base_url); !u) return tl::unexpected(where + ".base_url: " + u.error());
  if (auto r = str("model", e.model, true); !r) return r;
  if (auto r = str("api_key", e.api_key, false); !r) return r;
  for (auto [k, p] : {std::pair{"connect_timeout_s", &e.connect_timeout_s},
                      std::pair{"first_token_timeout_s", &e.first_token_timeout_s},
                      std::pair{"idle_timeout_s", &e.idle_timeout_s}, std::pair{"total_timeout_s", &e.total_timeout_s}})
    if (auto r = secs(k, *p); !r) return r;
  if (const auto it = j.find("num_ctx"); it != j.end()) {
    if (!it->is_number_integer() || it->get<long long>() < 512 || it->get<long long>() > 10'000'000)
      return tl::unexpected(where + ".num_ctx must be an integer of at least 512 tokens");
    e.num_ctx = it->get<int>();
  }
  if (const auto it = j.find("keep_alive"); it != j.end()) {
    if (it->is_string()) e.keep_alive = it->get<std::string>();
    else if (it->is_number_integer()) e.keep_alive = std::to_string(it->get<long long>());
    else return tl::unexpected(where + ".keep_alive must be a duration string (\"10m\") or seconds");
  }
  if (const auto it = j.find("think"); it != j.end()) {
    if (!it->is_boolean()) return tl::unexpected(where + ".think must be true or false");
    e.think = it->get<bool>();
  }
  return {};
}

}  // namespace

tl::expected<llm_settings, std::string> llm_settings_from_json(const json& j, const std::string& where) {
  llm_settings s;
  if (!j.is_object()) return tl::unexpected(where + " must be an object");
  if (!j.contains("endpoints")) {  // a single endpoint
    llm_endpoint e;
    if (auto r = read_endpoint(j, where, e); !r) return tl::unexpected(r.error());
    s.endpoints.push_back(std::move(e));
    return s;
  }
  for (const auto& [k, v] : j.items())
    if (k != "endpoints" && k != "max_retries_invalid" && k != "unhealthy_for_s")
      return tl::unexpected("unknown key '" + k + "' in " + where);
  const auto& eps = j["endpoints"];
  if (!eps.is_array()) return tl::unexpected(where + ".endpoints must be an array");
  for (std::size_t i = 0; i < eps.size(); ++i) {
    llm_endpoint e;
    if (auto r = read_endpoint(eps[i], where + ".endpoints[" + std::to_string(i) + "]", e); !r)
      return tl::unexpected(r.error());
    s.endpoints.push_back(std::move(e));
  }
  if (const auto it = j.find("max_retries_invalid"); it != j.end()) {
    if (!it->is_number_integer() || it->get<long long>() < 0 || it->get<long long>() > 5)
      return tl::unexpected(where + ".max_retries_invalid must be an integer from 0 to 5");
    s.max_retries_invalid = it->get<int>();
  }
  if (const auto it = j.find("unhealthy_for_s"); it != j.end()) {
    if (!it->is_number() || it->get<double>() < 0)
      return tl::unexpected(where + ".unhealthy_for_s must be a number of seconds >= 0");
    s.unhealthy_for_s = it->get<double>();
  }
  return s;
}

json to_json(const llm_settings& s) {
  json eps = json::array();
  for (const auto& e : s.endpoints) {
    eps.push_back({{"kind", e.kind},
                   {"base_url", e.base_url},
                   {"model", e.model},
                   {"api_key", e.api_key.empty() ? "" : "***"},
                   {"connect_timeout_s", e.connect_timeout_s},
                   {"first_token_timeout_s", e.first_token_timeout_s},
                   {"idle_timeout_s", e.idle_timeout_s},
                   {"total_timeout_s", e.total_timeout_s},
                   {"num_ctx", e.num_ctx},
                   {"keep_alive", e.keep_alive},
                   {"think", e.think}});
  }
  return {{"endpoints", std::move(eps)}, {"max_retries_invalid", s.max_retries_invalid},
          {"unhealthy_for_s", s.unhealthy_for_s}};
}

}  // namespace llmaterial::llm
