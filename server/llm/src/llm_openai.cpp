// OpenAI-compatible chat client: POST /v1/chat/completions with SSE (peers.md C, E.5–E.10).
// Speaks the common subset llama.cpp, vLLM, LM Studio and Ollama's /v1 layer accept; no
// server-specific thinking switches are sent (OpenAI itself rejects unknown parameters), the
// reasoning is read from whichever field the server uses.
#include <chrono>

#include "llm_internal.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

namespace {

using steady = std::chrono::steady_clock;

nlohmann::json request_body(const llm_endpoint& e, const chat_request& r) {
  nlohmann::json msgs = nlohmann::json::array();
  for (const auto& m : r.messages) msgs.push_back({{"role", m.role}, {"content", m.content}});
  nlohmann::json body = {{"model", e.model}, {"messages", std::move(msgs)}, {"stream", r.stream},
                         {"temperature", r.temperature}};
  if (r.stream) body["stream_options"] = {{"include_usage", true}};
  if (r.max_tokens) body["max_tokens"] = *r.max_tokens;
  // The OpenAI shape, which llama.cpp, vLLM, LM Studio (json_schema or text only) and Ollama's /v1
  // all accept; json_object is avoided because LM Studio rejects it (peers.md C.3).
  if (r.schema) {
    body["response_format"] = {{"type", "json_schema"},
                               {"json_schema", {{"name", "material_identification"}, {"schema", *r.schema}, {"strict", true}}}};
  }
  return body;
}

std::string text_of(const nlohmann::json& obj, const char* key) {
  const auto it = obj.find(key);
  return it != obj.end() && it->is_string() ? it->get<std::string>() : std::string();
}

struct stream_state {
  chat_result out;
  bool done = false;          // [DONE] seen
  bool finished = false;      // a finish_reason seen
  bool got_token = false;
  std::optional<std::string> error;
  bool error_is_protocol = false;
};

// Reasoning arrives as reasoning_content (llama.cpp, LM Studio, DeepSeek, old vLLM) or reasoning
// (vLLM after the rename); read both (peers.md C.4).
void take_message(stream_state& st, const nlohmann::json& m, const chat_request& r) {
  if (!m.is_object()) return;  // `delta: null` happens
  std::string think = text_of(m, "reasoning_content");
  if (think.empty()) think = text_of(m, "reasoning");
  std::string content = text_of(m, "content");
  if (content.empty()) content = text_of(m, "refusal");  // keep it visible to the validator
  if (!think.empty() || !content.empty()) st.got_token = true;
  st.out.thinking += think;
  st.out.content += content;
  if (r.on_piece && (!think.empty() || !content.empty())) r.on_piece(think, content);
}

void take_usage(stream_state& st, const nlohmann::json& j) {
  const auto u = j.find("usage");
  if (u == j.end() || !u->is_object()) return;
  if (u->contains("prompt_tokens") && (*u)["prompt_tokens"].is_number())
    st.out.prompt_tokens = (*u)["prompt_tokens"].get<long long>();
  if (u->contains("completion_tokens") && (*u)["completion_tokens"].is_number())
    st.out.completion_tokens = (*u)["completion_tokens"].get<long long>();
}

void take_choices(stream_state& st, const nlohmann::json& j, const char* message_key, const chat_request& r) {
  const auto c = j.find("choices");
  // The usage chunk has choices [] — or null, or none at all on vLLM.
  if (c == j.end() || !c->is_array() || c->empty()) return;
  const auto& choice = (*c)[0];
  if (!choice.is_object()) return;
  if (const auto m = choice.find(message_key); m != choice.end()) take_message(st, *m, r);
  if (const auto f = choice.find("finish_reason"); f != choice.end() && f->is_string()) {
    st.out.finish_reason = f->get<std::string>();
    st.finished = true;
  }
}

void on_event(stream_state& st, std::string_view data, bool is_error, const chat_request& r, const std::string& url) {
  if (st.error || st.done) return;
  std::string_view d = data;
  while (!d.empty() && (d.front() == ' ' || d.front() == '\t')) d.remove_prefix(1);
  if (d == "[DONE]") {
    st.done = true;
    return;
  }
  const auto j = nlohmann::json::parse(d, nullptr, false);
  if (is_error || (j.is_object() && (j.contains("error") || j.value("object", "") == "error"))) {
    st.error = "error mid-stream from " + url + ": " + error_body_message(d);
    return;
  }
  if (j.is_discarded() || !j.is_object()) {
    st.error = "bad SSE data from " + url + ": '" + std::string(d.substr(0, 120)) + "'";
    st.error_is_protocol = true;
    return;
  }
  take_choices(st, j, "delta", r);
  take_usage(st, j);
}

}  // namespace

tl::expected<chat_result, llm_error> openai_chat(const llm_endpoint& e, const chat_request& r) {
  const std::string url = detail::openai_url(e.base_url, "/chat/completions");
  http_request req;
  req.method = "POST";
  req.url = url;
  req.body = request_body(e, r).dump();
  req.timeouts = detail::timeouts_of(e, r.deadline);
  if (!e.api_key.empty()) req.headers.emplace_back("Authorization", "Bearer " + e.api_key);
  if (r.stream) req.headers.emplace_back("Accept", "text/event-stream");

  stream_state st;
  sse_parser parser;
  // A server that ignores "stream": true answers one JSON object; recognise it by its first byte.
  enum class framing { unknown, sse, json } mode = framing::unknown;
  std::string whole;
  const auto started = steady::now();
  bool first_token_late = false;
  const auto event = [&](std::string_view data, bool is_error) { on_event(st, data, is_error, r, url); };
  const auto sink = [&](std::string_view piece) {
    if (mode == framing::unknown) {
      const auto b = piece.find_first_not_of(" \t\r\n");
      if (b != std::string_view::npos) mode = piece[b] == '{' ? framing::json : framing::sse;
    }
    if (mode == framing::json) {
      whole.append(piece);
      return whole.size() < (64u << 20);
    }
    parser.feed(piece, event);
    if (st.error || st.done) return false;
    // Keep-alive comments arrive during long prompt processing; they are not tokens.
    if (!st.got_token &&
        std::chrono::duration<double>(steady::now() - started).count() > e.first_token_timeout_s) {
      first_token_late = true;
      return false;
    }
    return true;
  };
  auto res = http_fetch(req, sink);
  if (!res && res.error().what != http_error::kind::aborted)
    return tl::unexpected(detail::from_http(res.error(), e, true));
  if (res && (res->status < 200 || res->status >= 300)) return tl::unexpected(detail::from_status(*res, url, e));
  if (first_token_late)
    return tl::unexpected(llm_error{llm_error::kind::timeout, "no first token within " +
                                                                  detail::seconds_text(e.first_token_timeout_s) +
                                                                  " from " + url +
                                                                  " (first-token timeout; keep-alive pings only)"});
  if (mode == framing::json) {
    const auto j = nlohmann::json::parse(whole, nullptr, false);
    if (j.is_discarded() || !j.is_object())
      return tl::unexpected(llm_error{llm_error::kind::protocol,
                                      url + " answered with a body that is neither SSE nor JSON: " +
                                          error_body_message(whole)});
    if (j.contains("error") || j.value("object", "") == "error")
      return tl::unexpected(llm_error{llm_error::kind::server, url + " answered an error: " + error_body_message(whole)});
    take_choices(st, j, "message", r);
    take_usage(st, j);
    if (!st.finished && st.out.content.empty() && st.out.thinking.empty())
      return tl::unexpected(llm_error{llm_error::kind::protocol, url + " answered JSON without choices: " +
                                                                     error_body_message(whole)});
    st.done = true;
  } else if (!st.error && !st.done) {
    parser.finish(event);
  }
  if (st.error)
    return tl::unexpected(llm_error{st.error_is_protocol ? llm_error::kind::protocol : llm_error::kind::server, *st.error});
  // Some servers end without [DONE] after the finish_reason; a stream with neither was cut off.
  if (!st.done && !st.finished) {
    const std::string why = res && !res->complete ? res->incomplete_reason : "no finish_reason and no [DONE]";
    return tl::unexpected(llm_error{llm_error::kind::protocol,
                                    "stream from " + url + " ended early (" + why + ") after " +
                                        std::to_string(st.out.content.size() + st.out.thinking.size()) +
                                        " characters"});
  }
  auto [answer, inline_thinking] = split_think_tags(st.out.content);
  if (!inline_thinking.empty() || answer.size() != st.out.content.size()) {
    st.out.thinking += (st.out.thinking.empty() || inline_thinking.empty() ? "" : "\n") + inline_thinking;
    st.out.content = answer;
  }
  return st.out;
}

}  // namespace llmaterial::llm
