// Wire-level pieces shared by the Ollama and OpenAI-compatible clients: stream framing (NDJSON,
// SSE), error bodies in every shape peers.md C.5 lists, the endpoint health check and dispatch.
#include <cstdio>

#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"
#include "llm_internal.hpp"

namespace llmaterial::llm {

std::string describe(const llm_endpoint& e) {
  return (e.kind.empty() ? std::string("llm") : e.kind) + " at " + e.base_url +
         (e.model.empty() ? std::string() : " (model " + e.model + ")");
}

namespace {
// Appends `bytes` to `buf` and calls `line` for each complete line (without '\n' / '\r\n'),
// keeping the unfinished rest in `buf`. Both stream framings are line-based.
template <class F>
void for_each_complete_line(std::string& buf, std::string_view bytes, F&& line) {
  buf.append(bytes);
  std::size_t start = 0;
  for (;;) {
    const auto nl = buf.find('\n', start);
    if (nl == std::string::npos) break;
    std::string_view l(buf.data() + start, nl - start);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    line(l);
    start = nl + 1;
  }
  buf.erase(0, start);
}
}  // namespace

void ndjson_splitter::feed(std::string_view bytes, const std::function<void(std::string_view)>& line) {
  for_each_complete_line(buf_, bytes, [&](std::string_view l) {
    if (l.find_first_not_of(" \t") != std::string_view::npos) line(l);
  });
}

void ndjson_splitter::finish(const std::function<void(std::string_view)>& line) {
  std::string rest;
  rest.swap(buf_);
  std::string_view l(rest);
  while (!l.empty() && (l.back() == '\r' || l.back() == ' ')) l.remove_suffix(1);
  if (l.find_first_not_of(" \t") != std::string_view::npos) line(l);
}

void sse_parser::dispatch(const std::function<void(std::string_view, bool)>& event) {
  if (has_data_) {
    std::string_view d(data_);
    if (!d.empty() && d.back() == '\n') d.remove_suffix(1);
    event(d, event_name_ == "error");
  }
  data_.clear();
  event_name_.clear();
  has_data_ = false;
}

void sse_parser::line(std::string_view l, const std::function<void(std::string_view, bool)>& event,
                      const std::function<void()>& comment) {
  if (l.empty()) {
    dispatch(event);
    return;
  }
  if (l.front() == ':') {  // ": keep-alive", ": ping" — never JSON
    if (comment) comment();
    return;
  }
  const auto colon = l.find(':');
  std::string_view field = l.substr(0, colon), value;
  if (colon != std::string_view::npos) {
    value = l.substr(colon + 1);
    if (!value.empty() && value.front() == ' ') value.remove_prefix(1);
  }
  if (field == "data") {
    data_.append(value);
    data_ += '\n';
    has_data_ = true;
  } else if (field == "event") {
    event_name_ = std::string(value);
  } else if (field == "error") {
    // Some 2025 llama.cpp builds framed mid-stream errors as an `error:` field; SDKs dropped them.
    dispatch(event);
    event(value, true);
  }
}

void sse_parser::feed(std::string_view bytes, const std::function<void(std::string_view, bool)>& event,
                      const std::function<void()>& comment) {
  for_each_complete_line(buf_, bytes, [&](std::string_view l) { line(l, event, comment); });
}

void sse_parser::finish(const std::function<void(std::string_view, bool)>& event) {
  if (!buf_.empty()) {
    std::string rest;
    rest.swap(buf_);
    if (!rest.empty() && rest.back() == '\r') rest.pop_back();
    line(rest, event, {});
  }
  dispatch(event);
}

namespace {

std::string scalar_text(const nlohmann::json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_null()) return {};
  return v.dump();
}

std::string clip(std::string s, std::size_t n = 300) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  if (s.size() > n) s = s.substr(0, n) + "...";
  return s;
}

// "message (type, code)" with whatever of type/code is present.
std::string with_details(std::string message, const nlohmann::json& obj) {
  std::string extra;
  for (const char* k : {"type", "code"}) {
    if (const auto it = obj.find(k); it != obj.end() && !it->is_null()) {
      const std::string t = scalar_text(*it);
      if (!t.empty() && message.find(t) == std::string::npos) extra += (extra.empty() ? "" : ", ") + t;
    }
  }
  // llama.cpp's exceed_context_size_error carries the sizes that matter (PR #15780).
  if (obj.contains("n_prompt_tokens") && obj.contains("n_ctx")) {
    extra += (extra.empty() ? "" : ", ") + std::string("prompt ") + scalar_text(obj["n_prompt_tokens"]) +
             " tokens, n_ctx " + scalar_text(obj["n_ctx"]);
  }
  if (message.empty()) message = "(no message)";
  return extra.empty() ? message : message + " (" + extra + ")";
}

}  // namespace

std::string error_body_message(std::string_view body) {
  const auto b = body.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return "(empty body)";
  const auto j = nlohmann::json::parse(body.substr(b), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return clip(std::string(body.substr(b)));
  if (const auto e = j.find("error"); e != j.end()) {
    if (e->is_object()) return clip(with_details(scalar_text(e->value("message", nlohmann::json())), *e));
    if (e->is_string()) return clip(e->get<std::string>());
  }
  if (j.value("object", "") == "error" && j.contains("message"))  // vLLM < 0.10.1
    return clip(with_details(scalar_text(j["message"]), j));
  if (const auto d = j.find("detail"); d != j.end()) {  // FastAPI-based servers
    if (d->is_string()) return clip(d->get<std::string>());
    if (d->is_array()) {
      std::string all;
      for (const auto& item : *d) {
        std::string one = item.is_object() ? scalar_text(item.value("msg", nlohmann::json())) : scalar_text(item);
        if (item.is_object() && item.contains("loc")) one += " at " + item["loc"].dump();
        all += (all.empty() ? "" : "; ") + one;
      }
      return clip(all);
    }
    return clip(d->dump());
  }
  if (const auto m = j.find("message"); m != j.end()) return clip(with_details(scalar_text(*m), j));
  return clip(j.dump());
}

namespace detail {

std::string seconds_text(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%g s", s);
  return b;
}

std::string join_url(const std::string& base, const std::string& path) {
  std::string b = base;
  while (!b.empty() && b.back() == '/') b.pop_back();
  return b + path;
}

std::string openai_url(const std::string& base, const std::string& path) {
  std::string b = base;
  while (!b.empty() && b.back() == '/') b.pop_back();
  // OpenAI SDKs configure base URLs that end in /v1; accept both spellings.
  if (b.size() >= 3 && b.compare(b.size() - 3, 3, "/v1") == 0) b.resize(b.size() - 3);
  return b + "/v1" + path;
}

llm_error from_http(const http_error& e, const llm_endpoint& ep, bool streaming_llm) {
  using k = http_error::kind;
  switch (e.what) {
    case k::bad_url:
      return {llm_error::kind::unsupported, e.message};
    case k::resolve:
    case k::connect:
    case k::connect_timeout:
      return {llm_error::kind::unreachable, e.message};
    case k::first_byte_timeout:
      if (streaming_llm) {
        return {llm_error::kind::timeout,
                "no first token within " + seconds_text(ep.first_token_timeout_s) + " from " + ep.base_url +
                    " (first-token timeout; the model may still be loading)"};
      }
      return {llm_error::kind::timeout, e.message};
    case k::idle_timeout:
    case k::total_timeout:
      return {llm_error::kind::timeout, e.message};
    case k::io:
    case k::protocol:
    case k::aborted:
      break;
  }
  return {llm_error::kind::protocol, e.message};
}

llm_error from_status(const http_response& r, const std::string& url, const llm_endpoint& ep) {
  std::string msg = error_body_message(r.body);
  std::string hint;
  if (r.status == 404 && ep.kind == "ollama" && !ep.model.empty())
    hint = " — is the model pulled? (ollama pull " + ep.model + ")";
  else if (r.status == 401 || r.status == 403)
    hint = " — check api_key";
  else if (r.status == 503)
    hint = " — the server is loading the model or overloaded; retry later";
  llm_error e{llm_error::kind::http, url + " answered HTTP " + std::to_string(r.status) + ": " + msg + hint};
  e.status = r.status;
  return e;
}

http_timeouts timeouts_of(const llm_endpoint& e, std::optional<std::chrono::steady_clock::time_point> deadline) {
  http_timeouts t;
  t.connect_s = e.connect_timeout_s;
  t.first_byte_s = e.first_token_timeout_s;
  t.idle_s = e.idle_timeout_s;
  t.total_s = e.total_timeout_s;
  if (deadline) {
    const double left = std::chrono::duration<double>(*deadline - std::chrono::steady_clock::now()).count();
    t.total_s = std::max(0.001, std::min(t.total_s, left));
  }
  return t;
}

}  // namespace detail

tl::expected<chat_result, llm_error> chat(const llm_endpoint& e, const chat_request& r) {
  if (e.kind == "ollama") return ollama_chat(e, r);
  if (e.kind == "openai") return openai_chat(e, r);
  return tl::unexpected(llm_error{llm_error::kind::unsupported,
                                  "unknown LLM kind '" + e.kind + "' for " + e.base_url + " (ollama or openai)"});
}

tl::expected<void, llm_error> check_health(const llm_endpoint& e) {
  const bool ollama = e.kind == "ollama";
  if (!ollama && e.kind != "openai")
    return tl::unexpected(llm_error{llm_error::kind::unsupported, "unknown LLM kind '" + e.kind + "'"});
  // OpenAI-compatible: healthy when it answers its model list. llama.cpp serves whatever it loaded
  // under any name, so the list is not matched against the model.
  if (!ollama) {
    auto served = list_openai_models(e);
    if (!served) return tl::unexpected(served.error());
    return {};
  }
  http_request req;
  req.method = "GET";
  req.url = detail::join_url(e.base_url, "/api/tags");
  req.timeouts = {e.connect_timeout_s, e.connect_timeout_s, e.connect_timeout_s, 3 * e.connect_timeout_s};
  auto res = http_fetch(req);
  if (!res) return tl::unexpected(detail::from_http(res.error(), e, false));
  if (res->status != 200) return tl::unexpected(detail::from_status(*res, req.url, e));
  const auto j = nlohmann::json::parse(res->body, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    return tl::unexpected(llm_error{llm_error::kind::protocol, req.url + " did not answer JSON: " +
                                                                   error_body_message(res->body)});
  // Ollama lists "qwen3:8b" or "llama3.2:latest"; a configured "llama3.2" means ":latest".
  if (e.model.empty()) return {};
  const std::string want = e.model.find(':') == std::string::npos ? e.model + ":latest" : e.model;
  for (const auto& mdl : j.value("models", nlohmann::json::array())) {
    const std::string n = mdl.value("name", mdl.value("model", ""));
    if (n == e.model || n == want) return {};
  }
  return tl::unexpected(llm_error{llm_error::kind::http, "model '" + e.model + "' is not installed at " +
                                                             e.base_url + " (ollama pull " + e.model + ")"});
}

tl::expected<served_model, llm_error> first_served_model(const llm_endpoint& e) {
  auto served = list_openai_models(e);
  if (!served) return tl::unexpected(served.error());
  if (served->empty())
    return tl::unexpected(llm_error{llm_error::kind::http, detail::openai_url(e.base_url, "/models") +
                                                               " lists no model: load one, or pass --model"});
  served_model out{served->front(), {}};
  if (served->size() > 1)
    out.warning = describe(e) + ": no model configured; using '" + out.model + "', the first of the " +
                  std::to_string(served->size()) + " the server lists (pass --model to choose)";
  return out;
}

tl::expected<std::vector<std::string>, llm_error> list_openai_models(const llm_endpoint& e) {
  http_request req;
  req.method = "GET";
  req.url = detail::openai_url(e.base_url, "/models");
  req.timeouts = {e.connect_timeout_s, e.connect_timeout_s, e.connect_timeout_s, 3 * e.connect_timeout_s};
  if (!e.api_key.empty()) req.headers.emplace_back("Authorization", "Bearer " + e.api_key);
  auto res = http_fetch(req);
  if (!res) return tl::unexpected(detail::from_http(res.error(), e, false));
  if (res->status != 200) return tl::unexpected(detail::from_status(*res, req.url, e));
  const auto j = nlohmann::json::parse(res->body, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("data") || !j["data"].is_array())
    return tl::unexpected(llm_error{llm_error::kind::protocol, req.url + " did not answer a model list: " +
                                                                   error_body_message(res->body)});
  std::vector<std::string> ids;
  for (const auto& m : j["data"])
    if (m.is_object() && m.contains("id") && m["id"].is_string()) ids.push_back(m["id"].get<std::string>());
  return ids;
}

}  // namespace llmaterial::llm
