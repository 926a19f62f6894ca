#pragma once
/// A fake Ollama server speaking the native API as Ollama does (peers.md B.1): `POST /api/chat`
/// streamed as NDJSON (application/x-ndjson, chunked) or one object when `"stream": false`,
/// `message.thinking` chunks when `think` is on (inline `<think>` tags in content when it is not),
/// a final `done: true` chunk with `done_reason` and nanosecond stats, mid-stream `{"error": ...}`
/// lines with HTTP 200, 404 for unknown models, 400 for `think` on a model without thinking,
/// `POST /api/embed` (batch `input`, 2-D `embeddings`), `GET /api/tags`. Replies to /api/chat are
/// scripted per test (a FIFO, then a default). Thread-safe.
#include <chrono>
#include <deque>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "fake_http_server.hpp"

namespace llmaterial::test {

struct ollama_chat_script {
  int status = 200;         ///< not 200: `error_body` is sent with this status, nothing streamed
  std::string error_body;   ///< e.g. {"error":"model is loading"}
  std::vector<std::string> thinking;  ///< message.thinking pieces, one NDJSON line each
  std::vector<std::string> content;   ///< message.content pieces
  std::string done_reason = "stop";   ///< "stop" | "length"
  std::optional<std::string> error_mid_stream;  ///< after the pieces: a line {"error": ...}, no done
  bool close_before_done = false;     ///< cut the connection after the pieces (no final chunk)
  std::chrono::milliseconds first_token_delay{0};  ///< before the first line (model loading)
  std::chrono::milliseconds piece_delay{0};        ///< between lines
  bool headers_first = false;         ///< send the headers before the first-token delay
  long long prompt_eval_count = 420, eval_count = 64;
};

class fake_ollama {
 public:
  fake_ollama();
  std::string base_url() const { return server_.base_url(); }
  unsigned short port() const { return server_.port(); }

  /// Queues the reply to the next /api/chat request.
  void push_chat(ollama_chat_script s);
  /// The reply when the queue is empty (default: a 500 saying nothing was scripted).
  void set_default_chat(ollama_chat_script s);
  /// Consulted when the queue is empty, before the default: a reply computed from the request
  /// (e.g. one that cites the chunk ids the prompt offered). Returning nullopt falls through.
  using chat_responder = std::function<std::optional<ollama_chat_script>(const recorded_request&)>;
  void set_chat_responder(chat_responder f);
  /// Installed models (default {"qwen3:8b", "nomic-embed-text:latest"}); others get 404.
  void set_models(std::vector<std::string> models);
  /// Whether chat models accept `think: true` (default true); false answers 400 like Ollama.
  void set_thinking_capable(bool b);
  /// Status of GET /api/tags (default 200).
  void set_tags_status(int status);
  /// Length of /api/embed vectors (default 8).
  void set_embed_dimension(int d);

  std::vector<recorded_request> requests() const { return server_.requests(); }
  std::vector<recorded_request> requests_to(const std::string& path) const { return server_.requests_to(path); }
  void stop() { server_.stop(); }

  /// A reasoning-pass reply: the trace as thinking pieces, a short text conclusion as content.
  static ollama_chat_script reasoning(const std::string& thinking, const std::string& content = "");
  /// An answer-pass reply: `answer` serialised and streamed in a few content pieces.
  static ollama_chat_script answer(const std::string& answer_text);

 private:
  void handle(const recorded_request& r, response_writer& w);
  void chat(const recorded_request& r, response_writer& w);
  void embed(const recorded_request& r, response_writer& w);
  bool installed(const std::string& model) const;

  mutable std::mutex mu_;
  std::deque<ollama_chat_script> queue_;
  std::optional<ollama_chat_script> default_;
  chat_responder responder_;
  std::vector<std::string> models_{"qwen3:8b", "nomic-embed-text:latest"};
  bool thinking_capable_ = true;
  int tags_status_ = 200;
  int embed_dim_ = 8;
  fake_http_server server_;  // last: its threads use the members above
};

/// Deterministic embedding of a text (hashed words, not normalised) — shared by both fakes.
std::vector<double> fake_embedding(const std::string& text, int dimension);

/// Splits a text into pieces of about `n` bytes (on UTF-8 boundaries) for streaming.
std::vector<std::string> split_pieces(const std::string& text, std::size_t n = 24);

}  // namespace llmaterial::test
