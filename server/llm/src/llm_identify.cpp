// The LLM reasoner's protocol, per endpoint:
//
//   1. reasoning pass — system + user prompt, streamed, no schema, `think` as configured. The model
//      reasons freely; a thinking model's trace arrives separately (message.thinking,
//      reasoning_content, reasoning, <think> tags), the rest as text.
//   2. answer pass — the same conversation plus the reasoning as the assistant turn and a short
//      request for the verdict, constrained by answer_schema() (Ollama `format`, OpenAI
//      `response_format` json_schema), thinking off.
//   3. validation — parse and check the answer (identification_from_answer); when invalid, say what
//      was wrong and ask again (settings.max_retries_invalid times), then give up on the endpoint.
//
// Why two passes: a grammar constrains the whole output, so thinking is suppressed or lands in the
// wrong field on every peer (peers.md C.3); a free pass keeps the reasoning and the verdict stays a
// short, schema-valid object. Ollama's prompt cache makes the second pass cheap (same prefix).
#include <algorithm>
#include <cctype>

#include "llm_internal.hpp"
#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

namespace {

using steady = std::chrono::steady_clock;

constexpr int answer_reserve_tokens = 768;  // the JSON verdict: a few hundred tokens
constexpr std::size_t citation_text_chars = 500;

bool blank(const std::string& s) { return s.find_first_not_of(" \t\r\n") == std::string::npos; }

std::string shorten_text(const std::string& s, std::size_t n) {
  if (s.size() <= n) return s;
  std::size_t cut = s.rfind(' ', n);
  if (cut == std::string::npos || cut < n / 2) cut = n;
  while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;  // keep UTF-8 whole
  return s.substr(0, cut) + "…";
}

std::string prefix_text(const std::string& s, std::size_t n = 160) {
  std::string p = s.substr(0, std::min(n, s.size()));
  for (char& c : p)
    if (c == '\n' || c == '\r') c = ' ';
  return s.size() > n ? p + "..." : p;
}

int reasoning_reserve(int num_ctx) { return std::clamp(num_ctx / 4, 1024, 4096); }

void resolve_citations(rag::identification& id, std::span<const rag::hit> hits) {
  for (auto& c : id.citations) {
    const auto it = std::find_if(hits.begin(), hits.end(), [&](const rag::hit& h) { return h.chunk.id == c.chunk_id; });
    if (it == hits.end()) continue;  // identification_from_answer only keeps allowed ids
    c.document = it->chunk.document;
    // The page of the passage that matched the query: where the sentence the model read is.
    if (it->chunk.paged) c.page = it->passage.page;
    c.text = shorten_text(it->chunk.text, citation_text_chars);
  }
}

tl::expected<rag::identification, llm_error> attempt(const llm_settings& settings, const llm_endpoint& configured,
                                                     const rag::measurement& m, std::span<const rag::hit> hits,
                                                     bool rag) {
  if (configured.kind != "ollama" && configured.kind != "openai")
    return tl::unexpected(llm_error{llm_error::kind::unsupported, "unknown LLM kind '" + configured.kind + "' (ollama or openai)"});
  std::vector<std::string> warnings;
  llm_endpoint e = configured;
  // The whole attempt, model discovery included, counts against total_timeout_s.
  const auto deadline = steady::now() + std::chrono::duration_cast<steady::duration>(
                                            std::chrono::duration<double>(std::max(0.001, e.total_timeout_s)));
  if (e.kind == "openai" && e.model.empty()) {
    // No model configured: ask the server what it serves (llama.cpp answers any name, vLLM and LM
    // Studio only the ones they loaded).
    auto served = first_served_model(e);
    if (!served) return tl::unexpected(served.error());
    e.model = served->model;
    if (!served->warning.empty()) warnings.push_back(served->warning);
  }
  const std::string who = describe(e) + ": ";

  llm_prompt prompt = build_prompt(m, hits, rag, e.num_ctx, reasoning_reserve(e.num_ctx));
  for (const auto& w : prompt.warnings) warnings.push_back(who + w);
  const std::string instructions = answer_instructions(prompt.chunk_ids);

  // Pass 1: free reasoning, bounded so that the answer pass still fits the context window.
  // Live pieces for dashboards: separate thinking fields go out as they are; content is split at
  // inline <think> tags (deepseek-r1 style) so thinking never shows as the answer.
  think_splitter splitter;
  auto forward = [&](std::string_view thinking, std::string_view content) {
    if (!settings.on_token) return;
    if (!thinking.empty()) settings.on_token("thinking", thinking);
    if (!content.empty()) splitter.feed(content, settings.on_token);
  };
  if (settings.on_pass) settings.on_pass("reasoning");
  chat_request r1;
  r1.on_piece = forward;
  r1.messages = prompt.messages;
  r1.think = e.think;
  r1.deadline = deadline;
  r1.max_tokens = std::max(256, e.num_ctx - prompt.estimated_tokens - estimate_tokens(instructions) -
                                    answer_reserve_tokens);
  auto p1 = chat(e, r1);
  if (settings.on_token) splitter.finish(settings.on_token);
  if (!p1) return tl::unexpected(p1.error());
  const char* reason_field = e.kind == "ollama" ? "done_reason" : "finish_reason";
  if (p1->finish_reason == "length")
    warnings.push_back(who + "the reasoning pass stopped at the output limit (" + reason_field +
                       " \"length\"); the reasoning may be cut short");
  if (p1->prompt_tokens && *p1->prompt_tokens >= e.num_ctx)
    warnings.push_back(who + "the server evaluated " + std::to_string(*p1->prompt_tokens) +
                       " prompt tokens, the whole num_ctx " + std::to_string(e.num_ctx) +
                       ": the prompt was probably truncated (raise num_ctx)");

  // Pass 2: the verdict under the schema.
  std::string reasoning = blank(p1->content) ? p1->thinking : p1->content;
  const int room = e.num_ctx - prompt.estimated_tokens - estimate_tokens(instructions) - answer_reserve_tokens;
  if (estimate_tokens(reasoning) > room) {
    const std::size_t keep = static_cast<std::size_t>(std::max(0, room) * 3.5);
    std::size_t from = reasoning.size() > keep ? reasoning.size() - keep : 0;
    while (from < reasoning.size() && (static_cast<unsigned char>(reasoning[from]) & 0xC0) == 0x80) ++from;
    reasoning = "…" + reasoning.substr(from);  // the conclusions come last
    warnings.push_back(who + "the reasoning was shortened to its last ~" + std::to_string(std::max(0, room)) +
                       " tokens to fit num_ctx " + std::to_string(e.num_ctx) + " in the answer pass");
  }
  chat_request r2;
  r2.on_piece = forward;
  r2.messages = prompt.messages;
  if (!blank(reasoning)) r2.messages.push_back({"assistant", reasoning});
  r2.messages.push_back({"user", instructions});
  r2.schema = &rag::answer_schema();
  r2.think = false;
  r2.deadline = deadline;
  r2.max_tokens = answer_reserve_tokens * 2;

  if (settings.on_pass) settings.on_pass("answer");
  std::optional<rag::identification> id;
  std::string problem, last_text;
  const int tries = 1 + std::max(0, settings.max_retries_invalid);
  for (int t = 0; t < tries && !id; ++t) {
    auto p2 = chat(e, r2);
    if (settings.on_token) splitter.finish(settings.on_token);
    if (!p2) return tl::unexpected(p2.error());
    std::string text = p2->content;
    // vLLM with a reasoning parser may put the constrained JSON in the reasoning field (vllm#41132).
    if (blank(text) && !blank(p2->thinking)) text = p2->thinking;
    last_text = text;
    auto parsed = parse_answer_json(text);
    if (parsed) {
      auto v = rag::identification_from_answer(*parsed, prompt.chunk_ids);
      if (v) {
        id = std::move(*v);
        break;
      }
      problem = v.error().message;
    } else {
      problem = parsed.error();
    }
    if (p2->finish_reason == "length") problem += " (the answer was cut off at the output limit)";
    if (t + 1 < tries) {
      warnings.push_back(who + "answer " + std::to_string(t + 1) + " was invalid (" + problem + "); asked again");
      r2.messages.push_back({"assistant", text});
      r2.messages.push_back({"user", retry_instructions(problem, prompt.chunk_ids)});
    }
  }
  if (!id)
    return tl::unexpected(llm_error{llm_error::kind::invalid_answer,
                                    "the final answer was invalid after " + std::to_string(tries) +
                                        " attempt(s): " + problem + "; last answer: '" + prefix_text(last_text) + "'"});

  id->backend = e.kind;
  id->model = e.model;
  id->rag = rag;
  resolve_citations(*id, hits);
  std::string trace = p1->thinking;
  if (!blank(p1->content)) trace += (blank(trace) ? "" : "\n\n") + p1->content;
  if (!blank(trace)) id->thinking = trace;
  for (auto& w : id->warnings) w = who + w;
  warnings.insert(warnings.end(), id->warnings.begin(), id->warnings.end());
  id->warnings = std::move(warnings);
  return std::move(*id);
}

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : sep) + x;
  return s;
}

}  // namespace

tl::expected<rag::identification, std::string> llm_identify(endpoint_pool& pool, const llm_settings& settings,
                                                            const rag::measurement& m,
                                                            std::span<const rag::hit> hits, bool rag) {
  if (settings.endpoints.empty()) return tl::unexpected(std::string("no LLM endpoint is configured"));
  std::vector<std::string> failures;
  const auto order = pool.order(settings.endpoints, settings.unhealthy_for_s, &failures);
  for (const auto& e : order) {
    auto r = attempt(settings, e, m, hits, rag);
    if (r) {
      pool.mark_ok(e);
      if (!failures.empty()) r->warnings.insert(r->warnings.begin(), "answered by " + describe(e) + " after: " + join(failures, "; "));
      return std::move(*r);
    }
    failures.push_back(describe(e) + ": " + r.error().message);
    // A bad answer says nothing about the server's health; everything else keeps work away for a while.
    if (r.error().transient()) pool.mark_failed(e, r.error().message, settings.unhealthy_for_s);
  }
  return tl::unexpected(join(failures, "; "));
}

tl::expected<rag::identification, std::string> llm_identify(const llm_settings& settings, const rag::measurement& m,
                                                            std::span<const rag::hit> hits, bool rag) {
  return llm_identify(global_llm_pool(), settings, m, hits, rag);
}

rag::identification identify_with_fallback(const llm_settings* settings, const rag::measurement& m,
                                           std::span<const rag::hit> hits, bool rag) {
  if (!settings || settings->endpoints.empty()) return rag::builtin_identify(m, hits, rag);
  auto r = llm_identify(*settings, m, hits, rag);
  if (r) return std::move(*r);
  rag::identification id = rag::builtin_identify(m, hits, rag);
  id.backend = "builtin";
  id.warnings.push_back("no LLM answered, fell back to builtin: " + r.error());
  return id;
}

}  // namespace llmaterial::llm
