#include "fake_openai.hpp"

#include <algorithm>

#include "fake_ollama.hpp"  // fake_embedding, split_pieces

namespace llmaterial::test {

using ojson = nlohmann::ordered_json;

namespace {

constexpr long long created = 1748779200;

}  // namespace

std::string openai_error_object(const std::string& message, const std::string& type, const std::string& code) {
  return ojson{{"error", {{"message", message}, {"type", type}, {"param", nullptr}, {"code", code}}}}.dump();
}
std::string llamacpp_error(int code, const std::string& message, const std::string& type) {
  return ojson{{"error", {{"code", code}, {"message", message}, {"type", type}}}}.dump();
}
std::string string_error(const std::string& message) { return ojson{{"error", message}}.dump(); }
std::string vllm_flat_error(const std::string& message, const std::string& type, int code) {
  return ojson{{"object", "error"}, {"message", message}, {"type", type}, {"param", nullptr}, {"code", code}}.dump();
}
std::string detail_error(const std::string& message) { return ojson{{"detail", message}}.dump(); }

fake_openai::fake_openai() : server_([this](const recorded_request& r, response_writer& w) { handle(r, w); }) {}

void fake_openai::push_chat(openai_chat_script s) {
  std::lock_guard lock(mu_);
  queue_.push_back(std::move(s));
}
void fake_openai::set_default_chat(openai_chat_script s) {
  std::lock_guard lock(mu_);
  default_ = std::move(s);
}
void fake_openai::set_models(std::vector<std::string> models) {
  std::lock_guard lock(mu_);
  models_ = std::move(models);
}
void fake_openai::set_route_by_model(bool on) {
  std::lock_guard lock(mu_);
  route_by_model_ = on;
}
void fake_openai::set_models_status(int status) {
  std::lock_guard lock(mu_);
  models_status_ = status;
}
void fake_openai::set_api_key(std::string key) {
  std::lock_guard lock(mu_);
  api_key_ = std::move(key);
}
void fake_openai::set_embed_dimension(int d) {
  std::lock_guard lock(mu_);
  embed_dim_ = d;
}
void fake_openai::set_embed_reversed(bool b) {
  std::lock_guard lock(mu_);
  embed_reversed_ = b;
}


openai_chat_script fake_openai::reasoning(const std::string& reasoning, const std::string& content) {
  openai_chat_script s;
  s.reasoning = split_pieces(reasoning);
  s.content = split_pieces(content);
  return s;
}

openai_chat_script fake_openai::answer(const std::string& answer_text) {
  openai_chat_script s;
  s.content = split_pieces(answer_text, 19);
  return s;
}

void fake_openai::handle(const recorded_request& r, response_writer& w) {
  std::string key;
  {
    std::lock_guard lock(mu_);
    key = api_key_;
  }
  if (!key.empty() && r.header("authorization") != "Bearer " + key) {
    w.send(401, "application/json",
           openai_error_object("Incorrect API key provided.", "invalid_request_error", "invalid_api_key"));
    return;
  }
  if (r.method == "POST" && (r.targets("/v1/chat/completions") || r.targets("/v1/embeddings"))) {
    bool refuse = false;
    const std::string model = r.json.is_object() ? r.json.value("model", "") : "";
    {
      std::lock_guard lock(mu_);
      refuse = route_by_model_ && std::find(models_.begin(), models_.end(), model) == models_.end();
    }
    if (refuse) {
      w.send(404, "application/json", vllm_flat_error("The model `" + model + "` does not exist.", "NotFoundError", 404));
      return;
    }
  }
  if (r.method == "POST" && r.targets("/v1/chat/completions")) return chat(r, w);
  if (r.method == "POST" && r.targets("/v1/embeddings")) return embeddings(r, w);
  if (r.method == "GET" && r.targets("/v1/models")) {
    int status;
    std::vector<std::string> models;
    {
      std::lock_guard lock(mu_);
      status = models_status_;
      models = models_;
    }
    if (status == 503) {
      w.send(503, "application/json; charset=utf-8", llamacpp_error(503, "Loading model", "unavailable_error"));
      return;
    }
    if (status != 200) {
      w.send(status, "application/json; charset=utf-8", string_error("models unavailable"));
      return;
    }
    ojson data = ojson::array();
    for (const auto& m : models)
      data.push_back({{"id", m}, {"object", "model"}, {"created", created}, {"owned_by", "llamacpp"}});
    w.send(200, "application/json; charset=utf-8", ojson{{"object", "list"}, {"data", data}}.dump());
    return;
  }
  if (r.method == "GET" && r.targets("/health")) {
    w.send(200, "application/json; charset=utf-8", R"({"status":"ok"})");
    return;
  }
  w.send(404, "application/json; charset=utf-8", llamacpp_error(404, "File Not Found", "not_found_error"));
}

void fake_openai::chat(const recorded_request& r, response_writer& w) {
  const auto& j = r.json;
  if (!j.is_object() || !j.contains("messages") || !j["messages"].is_array()) {
    w.send(400, "application/json; charset=utf-8",
           openai_error_object("'messages' is a required property", "invalid_request_error", "invalid_request"));
    return;
  }
  const std::string model = j.value("model", "");
  openai_chat_script s;
  int n;
  {
    std::lock_guard lock(mu_);
    n = ++counter_;
    if (!queue_.empty()) {
      s = std::move(queue_.front());
      queue_.pop_front();
    } else if (default_) {
      s = *default_;
    } else {
      s.status = 500;
      s.error_body = llamacpp_error(500, "fake_openai: no reply scripted for this request", "server_error");
    }
  }
  if (s.status != 200) {
    w.send(s.status, "application/json; charset=utf-8", s.error_body);
    return;
  }
  const std::string id = "chatcmpl-fake" + std::to_string(n);
  const ojson usage = {{"prompt_tokens", 420}, {"completion_tokens", 64}, {"total_tokens", 484}};
  const bool stream = j.value("stream", false) && !s.ignore_stream;

  if (!stream) {
    if (s.first_token_delay.count() > 0 && !w.pause(s.first_token_delay)) return;
    std::string c, t;
    for (const auto& p : s.content) c += p;
    for (const auto& p : s.reasoning) t += p;
    ojson msg = {{"role", "assistant"}, {"content", c}};
    if (!t.empty()) msg[s.reasoning_field] = t;
    const ojson body = {{"id", id},
                        {"object", "chat.completion"},
                        {"created", created},
                        {"model", model},
                        {"choices", {{{"index", 0}, {"message", msg}, {"logprobs", nullptr}, {"finish_reason", s.finish_reason}}}},
                        {"usage", usage}};
    w.send(200, "application/json; charset=utf-8", body.dump());
    return;
  }

  if (!w.begin_chunked(200, "text/event-stream", {{"Cache-Control", "no-cache"}})) return;
  const auto event = [&](const std::string& data) { return w.chunk("data: " + data + "\n\n"); };
  const auto chunk_of = [&](ojson delta, const nlohmann::json& finish) {
    return ojson{{"id", id},
                 {"object", "chat.completion.chunk"},
                 {"created", created},
                 {"model", model},
                 {"system_fingerprint", "b5500-fake"},
                 {"choices", {{{"index", 0}, {"delta", std::move(delta)}, {"logprobs", nullptr}, {"finish_reason", finish}}}}}
        .dump();
  };
  // Prompt processing: keep-alive comments, which parsers that JSON-decode every line choke on.
  for (int i = 0; i < s.keep_alive_comments; ++i)
    if (!w.chunk(": keep-alive\n\n")) return;
  if (s.first_token_delay.count() > 0) {
    auto left = s.first_token_delay;
    while (left.count() > 0) {
      const auto step = std::min(left, std::max(s.keep_alive_interval, std::chrono::milliseconds(1)));
      if (!w.pause(step)) return;
      left -= step;
      if (s.keep_alive_comments > 0 && !w.chunk(": keep-alive\n\n")) return;
    }
  }
  ojson first = {{"role", "assistant"}};
  if (s.null_content_deltas) first["content"] = nullptr;
  else first["content"] = "";
  if (!event(chunk_of(first, nullptr))) return;
  const auto paced = [&](const std::string& data) {
    if (s.piece_delay.count() > 0 && !w.pause(s.piece_delay)) return false;
    return event(data);
  };
  for (const auto& t : s.reasoning) {
    ojson d = {{s.reasoning_field, t}};
    if (s.null_content_deltas) d["content"] = nullptr;
    if (!paced(chunk_of(d, nullptr))) return;
  }
  for (const auto& c : s.content)
    if (!paced(chunk_of({{"content", c}}, nullptr))) return;
  if (s.error_mid_stream) {
    if (s.error_as_sse_field) w.chunk("error: " + *s.error_mid_stream + "\n\n");
    else event(*s.error_mid_stream);
    w.end_chunked();
    return;
  }
  if (s.close_before_done) {
    w.close();
    return;
  }
  if (!event(chunk_of(ojson::object(), s.finish_reason))) return;
  if (s.usage_chunk) {
    ojson u = {{"id", id}, {"object", "chat.completion.chunk"}, {"created", created}, {"model", model}};
    u["choices"] = s.usage_choices_null ? ojson(nullptr) : ojson::array();
    u["usage"] = usage;
    if (!event(u.dump())) return;
  }
  if (s.send_done && !event("[DONE]")) return;
  w.end_chunked();
}

void fake_openai::embeddings(const recorded_request& r, response_writer& w) {
  const auto& j = r.json;
  std::vector<std::string> inputs;
  if (j.is_object() && j.contains("input") && j["input"].is_string()) inputs.push_back(j["input"].get<std::string>());
  if (j.is_object() && j.contains("input") && j["input"].is_array())
    for (const auto& x : j["input"]) inputs.push_back(x.is_string() ? x.get<std::string>() : x.dump());
  if (inputs.empty()) {
    w.send(400, "application/json; charset=utf-8",
           openai_error_object("'input' is a required property", "invalid_request_error", "invalid_request"));
    return;
  }
  int dim;
  bool reversed;
  {
    std::lock_guard lock(mu_);
    dim = embed_dim_;
    reversed = embed_reversed_;
  }
  ojson data = ojson::array();
  for (std::size_t i = 0; i < inputs.size(); ++i)
    data.push_back({{"object", "embedding"}, {"index", i}, {"embedding", fake_embedding(inputs[i], dim)}});
  if (reversed) std::reverse(data.begin(), data.end());
  w.send(200, "application/json; charset=utf-8",
         ojson{{"object", "list"},
               {"data", data},
               {"model", j.value("model", "")},
               {"usage", {{"prompt_tokens", 12}, {"total_tokens", 12}}}}
             .dump());
}

}  // namespace llmaterial::test
