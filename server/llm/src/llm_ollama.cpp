// Ollama native chat client: POST /api/chat, NDJSON stream (peers.md B.1, E.1–E.4).
#include <algorithm>
#include <cctype>
#include <chrono>

#include "llm_internal.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

namespace {

using steady = std::chrono::steady_clock;

// keep_alive accepts a duration string or a number of seconds; "-1" and "300" go as numbers so that
// servers which parse only one form still understand them.
nlohmann::json keep_alive_value(const std::string& s) {
  if (s.empty()) return nullptr;
  std::size_t i = (s[0] == '-') ? 1 : 0;
  if (i < s.size() && std::all_of(s.begin() + static_cast<long>(i), s.end(), [](unsigned char c) { return std::isdigit(c); }))
    return std::stoll(s);
  return s;
}

nlohmann::json request_body(const llm_endpoint& e, const chat_request& r, bool send_think) {
  nlohmann::json msgs = nlohmann::json::array();
  for (const auto& m : r.messages) msgs.push_back({{"role", m.role}, {"content", m.content}});
  nlohmann::json options = {{"num_ctx", e.num_ctx}, {"temperature", r.temperature}};
  if (r.max_tokens) options["num_predict"] = *r.max_tokens;
  nlohmann::json body = {{"model", e.model}, {"messages", std::move(msgs)}, {"stream", r.stream},
                         {"options", std::move(options)}};
  if (send_think) body["think"] = r.think;
  // The schema goes in `format` as is, not wrapped (peers.md E.5).
  if (r.schema) body["format"] = *r.schema;
  if (auto ka = keep_alive_value(e.keep_alive); !ka.is_null()) body["keep_alive"] = std::move(ka);
  return body;
}

struct stream_state {
  chat_result out;
  bool done = false;
  bool got_token = false;
  std::optional<std::string> error;       // {"error": ...} line or a bad line
  bool error_is_protocol = false;
};

// One NDJSON object (a streamed chunk, the final chunk, or the whole non-streamed reply).
void on_line(stream_state& st, std::string_view line, const chat_request& r, const std::string& url) {
  const auto j = nlohmann::json::parse(line, nullptr, false);
  if (j.is_discarded() || !j.is_object()) {
    st.error = "bad NDJSON line from " + url + ": '" + std::string(line.substr(0, 120)) + "'";
    st.error_is_protocol = true;
    return;
  }
  // A generation failure after streaming began: HTTP stays 200 and the stream ends with a line
  // holding only "error" (no done) — waiting for done would hang (peers.md E.2).
  if (const auto e = j.find("error"); e != j.end()) {
    st.error = "error mid-stream from " + url + ": " + error_body_message(line);
    return;
  }
  if (const auto m = j.find("message"); m != j.end() && m->is_object()) {
    const std::string think = m->contains("thinking") && (*m)["thinking"].is_string() ? (*m)["thinking"].get<std::string>() : "";
    const std::string content = m->contains("content") && (*m)["content"].is_string() ? (*m)["content"].get<std::string>() : "";
    if (!think.empty() || !content.empty()) st.got_token = true;
    st.out.thinking += think;
    st.out.content += content;
    if (r.on_piece && (!think.empty() || !content.empty())) r.on_piece(think, content);
  }
  if (j.value("done", false)) {
    st.done = true;
    st.out.finish_reason = j.value("done_reason", "stop");
    if (j.contains("prompt_eval_count") && j["prompt_eval_count"].is_number())
      st.out.prompt_tokens = j["prompt_eval_count"].get<long long>();
    if (j.contains("eval_count") && j["eval_count"].is_number())
      st.out.completion_tokens = j["eval_count"].get<long long>();
  }
}

tl::expected<chat_result, llm_error> call(const llm_endpoint& e, const chat_request& r, bool send_think) {
  const std::string url = detail::join_url(e.base_url, "/api/chat");
  http_request req;
  req.method = "POST";
  req.url = url;
  req.body = request_body(e, r, send_think).dump();
  req.timeouts = detail::timeouts_of(e, r.deadline);
  if (!e.api_key.empty()) req.headers.emplace_back("Authorization", "Bearer " + e.api_key);

  stream_state st;
  ndjson_splitter splitter;
  const auto started = steady::now();
  bool first_token_late = false;
  const auto line = [&](std::string_view l) {
    if (!st.error && !st.done) on_line(st, l, r, url);
  };
  const auto sink = [&](std::string_view piece) {
    splitter.feed(piece, line);
    if (st.error || st.done) return false;
    if (!st.got_token &&
        std::chrono::duration<double>(steady::now() - started).count() > e.first_token_timeout_s) {
      first_token_late = true;  // bytes arrive, but no token (e.g. empty chunks while loading)
      return false;
    }
    return true;
  };
  auto res = http_fetch(req, sink);
  if (!res && res.error().what != http_error::kind::aborted) return tl::unexpected(detail::from_http(res.error(), e, true));
  if (res && (res->status < 200 || res->status >= 300)) return tl::unexpected(detail::from_status(*res, url, e));
  if (first_token_late)
    return tl::unexpected(llm_error{llm_error::kind::timeout, "no first token within " +
                                                                  detail::seconds_text(e.first_token_timeout_s) +
                                                                  " from " + url + " (first-token timeout)"});
  if (!st.error && !st.done) splitter.finish(line);
  if (st.error) return tl::unexpected(llm_error{st.error_is_protocol ? llm_error::kind::protocol : llm_error::kind::server, *st.error});
  if (!st.done) {
    const std::string why = res && !res->complete ? res->incomplete_reason : "no final done:true line";
    return tl::unexpected(llm_error{llm_error::kind::protocol,
                                    "stream from " + url + " ended before done (" + why + ") after " +
                                        std::to_string(st.out.content.size() + st.out.thinking.size()) +
                                        " characters"});
  }
  // Servers or models that ignore `think` put the trace inline.
  auto [answer, inline_thinking] = split_think_tags(st.out.content);
  if (!inline_thinking.empty()) {
    st.out.thinking += (st.out.thinking.empty() ? "" : "\n") + inline_thinking;
    st.out.content = answer;
  }
  return st.out;
}

}  // namespace

tl::expected<chat_result, llm_error> ollama_chat(const llm_endpoint& e, const chat_request& r) {
  auto res = call(e, r, true);
  // `think: true` on a model without the thinking capability is a 400; the reasoning then simply
  // arrives as text, so ask again without it rather than failing the endpoint.
  if (!res && r.think && res.error().what == llm_error::kind::http && res.error().status == 400 &&
      res.error().message.find("does not support thinking") != std::string::npos) {
    chat_request plain = r;
    plain.think = false;
    return call(e, plain, false);
  }
  return res;
}

}  // namespace llmaterial::llm
