#pragma once
/// A fake OpenAI-compatible server (llama.cpp / vLLM / LM Studio flavours, peers.md C):
/// `POST /v1/chat/completions` streamed as SSE (`data: {...}\n\n`, `: keep-alive` comments,
/// a first delta with the role and null content, content / `reasoning_content` / `reasoning`
/// deltas, `<think>` tags inside content, a usage chunk with `choices: []` or null, `data: [DONE]`)
/// or one chat.completion object; error bodies in every shape of peers.md C.5, before the stream
/// or inside it (`data: {"error": ...}`, or the old llama.cpp `error:` field); `GET /v1/models`;
/// `POST /v1/embeddings` (optionally out of order, matched by `index`). Scripted per test.
#include <chrono>
#include <deque>
#include <optional>
#include <string>
#include <vector>

#include "fake_http_server.hpp"

namespace llmaterial::test {

struct openai_chat_script {
  int status = 200;        ///< not 200: `error_body` is sent with this status
  std::string error_body;  ///< see openai_error_* below
  std::vector<std::string> reasoning;             ///< reasoning deltas
  std::string reasoning_field = "reasoning_content";  ///< or "reasoning" (vLLM after the rename)
  std::vector<std::string> content;               ///< content deltas (may hold <think> tags)
  std::string finish_reason = "stop";
  int keep_alive_comments = 2;      ///< ": keep-alive" lines before the first token
  bool null_content_deltas = true;  ///< role-only first delta with "content": null, null content in reasoning deltas
  bool usage_chunk = true;          ///< the include_usage chunk before [DONE]
  bool usage_choices_null = false;  ///< vLLM style: "choices": null in the usage chunk
  std::optional<std::string> error_mid_stream;  ///< JSON sent as `data: <it>` after the pieces, then close
  bool error_as_sse_field = false;  ///< send the mid-stream error as `error: <json>` (2025 llama.cpp)
  bool close_before_done = false;   ///< cut the connection after the pieces
  bool send_done = true;            ///< `data: [DONE]`
  bool ignore_stream = false;       ///< answer one JSON object although stream was requested
  std::chrono::milliseconds first_token_delay{0};
  std::chrono::milliseconds keep_alive_interval{50};  ///< comment cadence during first_token_delay
  std::chrono::milliseconds piece_delay{0};
};

class fake_openai {
 public:
  fake_openai();
  std::string base_url() const { return server_.base_url(); }
  unsigned short port() const { return server_.port(); }

  void push_chat(openai_chat_script s);
  void set_default_chat(openai_chat_script s);
  /// Models listed by /v1/models (default {"qwen3-8b"}). Chat accepts any model (llama.cpp does)
  /// unless set_route_by_model(true).
  void set_models(std::vector<std::string> models);
  /// vLLM / LM Studio behaviour: a chat or embeddings request naming a model that is not listed
  /// gets 404 {"object":"error","message":"The model `x` does not exist.","type":"NotFoundError",...}.
  void set_route_by_model(bool on);
  /// Status of /v1/models (503 answers llama.cpp's "Loading model" body).
  void set_models_status(int status);
  /// When non-empty, requests without `Authorization: Bearer <key>` get 401.
  void set_api_key(std::string key);
  void set_embed_dimension(int d);
  /// Return /v1/embeddings data in reverse order (clients must use `index`).
  void set_embed_reversed(bool b);

  std::vector<recorded_request> requests() const { return server_.requests(); }
  std::vector<recorded_request> requests_to(const std::string& path) const { return server_.requests_to(path); }
  void stop() { server_.stop(); }

  static openai_chat_script reasoning(const std::string& reasoning, const std::string& content = "");
  static openai_chat_script answer(const std::string& answer_text);

 private:
  void handle(const recorded_request& r, response_writer& w);
  void chat(const recorded_request& r, response_writer& w);
  void embeddings(const recorded_request& r, response_writer& w);

  mutable std::mutex mu_;
  std::deque<openai_chat_script> queue_;
  std::optional<openai_chat_script> default_;
  std::vector<std::string> models_{"qwen3-8b"};
  int models_status_ = 200;
  bool route_by_model_ = false;
  std::string api_key_;
  int embed_dim_ = 8;
  bool embed_reversed_ = false;
  int counter_ = 0;
  fake_http_server server_;
};

/// OpenAI / vLLM >= 0.10.1: {"error":{"message","type","param","code"}} (code a string).
std::string openai_error_object(const std::string& message, const std::string& type, const std::string& code);
/// llama.cpp: {"error":{"code":<int>,"message","type"}}.
std::string llamacpp_error(int code, const std::string& message, const std::string& type);
/// LM Studio / Ollama: {"error":"<string>"}.
std::string string_error(const std::string& message);
/// vLLM < 0.10.1: {"object":"error","message","type","param","code"}.
std::string vllm_flat_error(const std::string& message, const std::string& type, int code);
/// FastAPI-based servers: {"detail":"..."}.
std::string detail_error(const std::string& message);

}  // namespace llmaterial::test
