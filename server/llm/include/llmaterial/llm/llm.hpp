#pragma once
/// LLM reasoners and remote embedders: clients of Ollama's native API (`/api/chat`, `/api/embed`,
/// `/api/tags`) and of OpenAI-compatible servers (llama.cpp, vLLM, LM Studio, Ollama's /v1 layer:
/// `/v1/chat/completions`, `/v1/embeddings`, `/v1/models`), an endpoint pool with health checks,
/// and the fallback to the built-in reasoner. Wire formats: shared/docs/peers.md B.1, C, E.
///
/// Protocol (documented choice, see llm_identify): two streamed calls per endpoint. A reasoning
/// pass without schema (Ollama `think` on; thinking arrives separately in `message.thinking` /
/// `reasoning_content` / `reasoning` / `<think>` tags), then a short answer pass that sends the
/// reasoning back as the assistant turn and asks for the verdict with the answer schema
/// (`format` / `response_format`), thinking off. Grammar-constrained decoding suppresses or
/// displaces thinking on every peer (peers.md C.3), hence two passes rather than one.
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/rag/embedder.hpp"
#include "llmaterial/rag/identification.hpp"
#include "llmaterial/rag/measurement.hpp"
#include "llmaterial/pipeline/error.hpp"
#include "llmaterial/pipeline/identify.hpp"
#include "llmaterial/rag/store.hpp"

namespace llmaterial::llm {

/// One LLM (or embedding) server. `base_url` is `http://host:port[/prefix]`; for "openai" a
/// trailing `/v1` is accepted (OpenAI-SDK style) and not doubled. Timeouts in seconds: connect
/// (TCP), first token (request sent → first reasoning/answer token, keep-alive pings do not
/// count), idle (between received pieces), total (one endpoint attempt, all calls included).
struct llm_endpoint {
  std::string kind;  ///< "ollama" | "openai"
  std::string base_url;
  std::string model;
  std::string api_key;  ///< "openai": sent as `Authorization: Bearer`; empty = no header
  double connect_timeout_s = 5, first_token_timeout_s = 120, idle_timeout_s = 60, total_timeout_s = 600;
  int num_ctx = 8192;              ///< context window; sent as options.num_ctx to Ollama, a budget for both
  std::string keep_alive = "10m";  ///< Ollama keep_alive ("10m", "-1", "0"); empty = server default
  bool think = true;               ///< ask for a separate reasoning trace in the reasoning pass
};

/// Endpoints tried in order of health (healthy first, in the configured order).
struct llm_settings {
  std::vector<llm_endpoint> endpoints;
  int max_retries_invalid = 1;     ///< extra answer calls when the final JSON fails validation
  double unhealthy_for_s = 30;     ///< how long a failed endpoint is skipped before a health check
  /// Runtime hook, not read from config: every streamed piece as it arrives, with its channel —
  /// "thinking" (Ollama `thinking`, `reasoning_content`, text inside `<think>` tags) or "answer".
  /// Called from the calling thread; may be empty.
  std::function<void(std::string_view channel, std::string_view text)> on_token;
  /// Runtime hook: called before each pass with "reasoning" (the free pass) or "answer" (the
  /// verdict under the schema, retries included), from the calling thread; may be empty.
  std::function<void(std::string_view pass)> on_pass;
};

/// "ollama at http://127.0.0.1:11434 (model qwen3:8b)" — how messages name an endpoint.
std::string describe(const llm_endpoint& e);

/// Reads LLM settings from a config object: {"endpoints": [{"kind", "base_url", "model", "api_key",
/// "connect_timeout_s", "first_token_timeout_s", "idle_timeout_s", "total_timeout_s", "num_ctx",
/// "keep_alive" (string or seconds), "think"}, ...], "max_retries_invalid", "unhealthy_for_s"}, or a
/// single endpoint object. `where` prefixes messages ("llm.endpoints[1].num_ctx must be a positive
/// integer"); unknown keys are errors so a typo does not silently fall back to a default.
tl::expected<llm_settings, std::string> llm_settings_from_json(const nlohmann::json& j,
                                                               const std::string& where = "llm");
/// The settings as JSON in the same shape, with api_key masked ("***" when set).
nlohmann::json to_json(const llm_settings& s);

/// Runs the LLM on the measurement and hits (`rag` = whether the hits came from retrieval). On any
/// endpoint failure (unreachable, HTTP error, timeout, mid-stream error, answer still invalid after
/// the retries) it tries the next endpoint; when all fail returns a message naming each endpoint and
/// why. The result has backend = kind, model = endpoint model, thinking = the reasoning trace,
/// citations resolved against `hits` (invented ids dropped with a warning), and warnings about
/// truncation (prompt dropped chunks to fit num_ctx, done_reason "length"). Thread-safe (health state
/// lives in global_llm_pool()).
tl::expected<rag::identification, std::string> llm_identify(const llm_settings& settings, const rag::measurement& m,
                                                            std::span<const rag::hit> hits, bool rag);

/// llm_identify, falling back to rag::builtin_identify when it fails; the fallback's warnings say
/// so and why ("ollama at ... (model ...): cannot connect ...; fell back to builtin"). Null
/// settings or no endpoints = builtin directly.
rag::identification identify_with_fallback(const llm_settings* settings, const rag::measurement& m,
                                           std::span<const rag::hit> hits, bool rag);

// ---------------------------------------------------------------------------------------------
// Prompt (llm_prompt.cpp)

struct chat_message {
  std::string role;  ///< system | user | assistant
  std::string content;
};

/// The prompt of the reasoning pass, fitted to a context budget.
struct llm_prompt {
  std::vector<chat_message> messages;      ///< system, user
  std::vector<long long> chunk_ids;        ///< ids of the chunks included (allowed citations)
  std::vector<std::string> warnings;       ///< chunks dropped to fit num_ctx, etc.
  int estimated_tokens = 0;
};

/// Token estimate used for budgeting: characters / 3.5, rounded up (conservative for English).
int estimate_tokens(std::string_view text);
/// The system message (role, honesty rule, categories, citation rule).
std::string system_prompt();
/// The user message: eight parameters with units and 68 % intervals, flags, geometry, notes, the
/// chunks as "[chunk 12] (document.md p.3) text", and the step-by-step instructions.
std::string user_prompt(const rag::measurement& m, std::span<const rag::hit> hits, bool rag);
/// Builds system + user, dropping the lowest-ranked hits (hits are best first) until the estimate
/// plus `reserve_tokens` for the model's output fits `num_ctx`; each drop is reported in warnings.
llm_prompt build_prompt(const rag::measurement& m, std::span<const rag::hit> hits, bool rag, int num_ctx,
                        int reserve_tokens);
/// The answer-pass request: the fields, the allowed chunk ids, "JSON only".
std::string answer_instructions(const std::vector<long long>& chunk_ids);
/// The retry request after an invalid answer, quoting the validation error.
std::string retry_instructions(const std::string& problem, const std::vector<long long>& chunk_ids);
/// Extracts the JSON object from an answer text: strips <think>…</think> and ``` fences, takes the
/// outermost {...}. Errors: what is wrong and a prefix of the text.
tl::expected<nlohmann::json, std::string> parse_answer_json(std::string_view text);
/// The streaming form of split_think_tags: feed content pieces as they arrive (a tag may be split
/// across pieces); `emit(channel, text)` gets "thinking" for text inside <think>…</think> and
/// "answer" for the rest. Holds back at most a partial tag ("<thi") between pieces.
class think_splitter {
 public:
  void feed(std::string_view piece, const std::function<void(std::string_view, std::string_view)>& emit);
  /// Delivers a held-back partial tag as text at the end of the stream.
  void finish(const std::function<void(std::string_view, std::string_view)>& emit);

 private:
  std::string held_;
  bool inside_ = false;
};

/// Splits inline reasoning tags off a text: returns {answer without tags, text inside the tags}.
/// Handles an unterminated <think> (all thinking) and a lone </think> (everything before it).
std::pair<std::string, std::string> split_think_tags(std::string_view text);

// ---------------------------------------------------------------------------------------------
// Chat clients (llm_ollama.cpp, llm_openai.cpp)

/// One chat call.
struct chat_request {
  std::vector<chat_message> messages;
  const nlohmann::json* schema = nullptr;  ///< constrain the answer to this JSON schema
  bool think = false;                      ///< ask for a separate reasoning trace
  bool stream = true;
  std::optional<int> max_tokens;
  double temperature = 0;                  ///< 0 is what structured output wants (peers.md B.1)
  /// Deadline of the whole endpoint attempt (llm_endpoint.total_timeout_s from its start).
  std::optional<std::chrono::steady_clock::time_point> deadline;
  /// Called with every reasoning / answer piece as it arrives (for live dashboards); may be empty.
  std::function<void(std::string_view thinking, std::string_view content)> on_piece;
};

struct chat_result {
  std::string content;        ///< the answer text (reasoning tags removed)
  std::string thinking;       ///< reasoning trace (message.thinking, reasoning_content, reasoning, <think>)
  std::string finish_reason;  ///< "stop", "length", ... (Ollama done_reason, OpenAI finish_reason)
  std::optional<long long> prompt_tokens, completion_tokens;
};

/// Kinds of chat/embedding failures; `transient` ones mark the endpoint unhealthy.
struct llm_error {
  enum class kind { unreachable, timeout, http, server, protocol, invalid_answer, unsupported } what = kind::server;
  std::string message;  ///< names the URL and what happened
  int status = 0;       ///< HTTP status when what == http
  bool transient() const noexcept { return what != kind::invalid_answer && what != kind::unsupported; }
};

/// POST {base}/api/chat (NDJSON stream, or one object when !stream). Sends model, messages,
/// stream, think, format (the schema), options {num_ctx, temperature, num_predict}, keep_alive.
tl::expected<chat_result, llm_error> ollama_chat(const llm_endpoint& e, const chat_request& r);
/// POST {base}/v1/chat/completions (SSE stream, or one object). Sends model, messages, stream,
/// stream_options.include_usage, temperature, max_tokens, response_format json_schema (strict).
tl::expected<chat_result, llm_error> openai_chat(const llm_endpoint& e, const chat_request& r);
/// ollama_chat or openai_chat by e.kind (unsupported for other kinds).
tl::expected<chat_result, llm_error> chat(const llm_endpoint& e, const chat_request& r);

/// Health check: GET /api/tags (and the model is installed) or GET /v1/models (answers 200 with a
/// model list). Uses connect_timeout_s for every phase.
tl::expected<void, llm_error> check_health(const llm_endpoint& e);

/// GET {base}/v1/models: the ids the OpenAI-compatible server serves, in its order. Used when no
/// model is configured: vLLM and LM Studio route by `model` and refuse a name they do not serve.
tl::expected<std::vector<std::string>, llm_error> list_openai_models(const llm_endpoint& e);

/// The model to use when none is configured: the first one list_openai_models gives, with a
/// warning naming the endpoint when the server lists several. Errors: those of
/// list_openai_models, and an empty list.
struct served_model {
  std::string model;
  std::string warning;  ///< empty when the server lists exactly one
};
tl::expected<served_model, llm_error> first_served_model(const llm_endpoint& e);

/// Reads the error message out of any error body shape of peers.md C.5: {"error":{"message",...}},
/// {"error":"..."}, {"object":"error","message"}, {"detail":"..."}, {"message":"..."}, plain text,
/// empty. Adds type/code when present ("Loading model (unavailable_error, 503)").
std::string error_body_message(std::string_view body);

/// Incremental parsers for the two stream framings; feed bytes as they arrive.
class ndjson_splitter {
 public:
  /// Appends bytes and calls `line` for each complete non-empty line (without '\n'/'\r').
  void feed(std::string_view bytes, const std::function<void(std::string_view)>& line);
  /// At the end of the body: delivers a last line that had no '\n' (a non-streamed object).
  void finish(const std::function<void(std::string_view)>& line);
  /// The incomplete tail (non-empty when the stream ended mid-line).
  const std::string& pending() const noexcept { return buf_; }

 private:
  std::string buf_;
};

class sse_parser {
 public:
  /// Appends bytes; calls `event` with the data of each complete event (multi-line data joined by
  /// '\n'). Comment lines (": keep-alive") call `comment` instead. `id:`/`retry:` are ignored;
  /// `event: error`, and the non-standard `error:` field some llama.cpp builds sent, give
  /// is_error = true.
  void feed(std::string_view bytes, const std::function<void(std::string_view data, bool is_error)>& event,
            const std::function<void()>& comment = {});
  /// At the end of the body: dispatches an event whose blank line never came.
  void finish(const std::function<void(std::string_view data, bool is_error)>& event);

 private:
  void line(std::string_view l, const std::function<void(std::string_view, bool)>& event,
            const std::function<void()>& comment);
  void dispatch(const std::function<void(std::string_view, bool)>& event);
  std::string buf_, data_, event_name_;
  bool has_data_ = false;
};

// ---------------------------------------------------------------------------------------------
// Endpoint pool (llm_pool.cpp)

/// Health bookkeeping for endpoints, keyed by kind + base URL + model. Thread-safe.
class endpoint_pool {
 public:
  using clock = std::chrono::steady_clock;
  /// `probe` is the health check run before a cooled-down endpoint is used again (default check_health).
  explicit endpoint_pool(std::function<tl::expected<void, llm_error>(const llm_endpoint&)> probe = {});

  /// The endpoints to try, in order: healthy ones in configured order, then those whose cooldown
  /// has expired and whose health check passes (re-marked unhealthy when it fails). Endpoints still
  /// cooling down are left out and described in `skipped` ("... skipped: unhealthy for another 12 s
  /// after: <last error>").
  std::vector<llm_endpoint> order(const std::vector<llm_endpoint>& endpoints, double unhealthy_for_s,
                                  std::vector<std::string>* skipped = nullptr);
  void mark_failed(const llm_endpoint& e, const std::string& why, double unhealthy_for_s);
  void mark_ok(const llm_endpoint& e);
  bool healthy(const llm_endpoint& e) const;
  void reset();

 private:
  struct state {
    clock::time_point until{};
    std::string why;
    bool failed = false;
  };
  static std::string key(const llm_endpoint& e);
  mutable std::mutex mu_;
  std::vector<std::pair<std::string, state>> states_;
  std::function<tl::expected<void, llm_error>(const llm_endpoint&)> probe_;
};

/// The process-wide pool llm_identify uses.
endpoint_pool& global_llm_pool();

/// llm_identify with an explicit pool (tests, or a daemon with its own).
tl::expected<rag::identification, std::string> llm_identify(endpoint_pool& pool, const llm_settings& settings,
                                                            const rag::measurement& m,
                                                            std::span<const rag::hit> hits, bool rag);

// ---------------------------------------------------------------------------------------------
// Remote embedders (llm_embed.cpp)

/// Ollama POST /api/embed with a batch `input` (truncate false, so an over-long text is an error
/// rather than a silent cut). model() = "ollama:<model>". `dimension` 0 = learned from the first
/// answer (dimension() probes the server once when asked before any embed). Vectors are
/// L2-normalised here. Errors: rag::error{backend, "<what> at <url>: ..."}. Thread-safe.
std::unique_ptr<rag::embedder> make_ollama_embedder(const llm_endpoint& e, int dimension = 0);
/// OpenAI-compatible POST /v1/embeddings (`data[i].embedding` ordered by `index`).
/// model() = "openai:<model>". Otherwise as make_ollama_embedder.
std::unique_ptr<rag::embedder> make_openai_embedder(const llm_endpoint& e, int dimension = 0);

// ---------------------------------------------------------------------------------------------
// What the pipeline is handed (llm_factories.cpp)

/// The reasoner stage for `settings`: identify_with_fallback over a copy of them (the built-in
/// reasoner when there are none). Thread-safe.
pipeline::reasoner make_reasoner(std::optional<llm_settings> settings);

/// An embedder by name: "builtin", or "ollama" / "openai" with `endpoint` (its model is the
/// embedding model; an OpenAI endpoint without one uses the first model the server lists, and the
/// warning, if any, is appended to `warnings`). Errors: invalid_argument (unknown name, no
/// endpoint), backend (model discovery failed).
pipeline::result<std::unique_ptr<rag::embedder>> make_embedder(const std::string& name,
                                                               const std::optional<llm_endpoint>& endpoint,
                                                               std::vector<std::string>* warnings = nullptr);

}  // namespace llmaterial::llm
