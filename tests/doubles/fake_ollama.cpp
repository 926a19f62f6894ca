#include "fake_ollama.hpp"

#include <cmath>

namespace llmaterial::test {

using ojson = nlohmann::ordered_json;  // Ollama's field order, so the bytes look like the real thing

namespace {

const char* created_at() { return "2025-06-01T12:00:00.123456789Z"; }

std::string error_json(const std::string& message) { return ojson{{"error", message}}.dump(); }

}  // namespace

std::vector<double> fake_embedding(const std::string& text, int dimension) {
  std::vector<double> v(static_cast<std::size_t>(std::max(1, dimension)), 0.0);
  std::string word;
  const auto add = [&] {
    if (word.empty()) return;
    std::uint64_t h = 1469598103934665603ull;
    for (unsigned char c : word) h = (h ^ c) * 1099511628211ull;
    v[h % v.size()] += ((h >> 32) & 1) ? 1.0 : -1.0;
    word.clear();
  };
  for (unsigned char c : text) {
    if (std::isalnum(c)) word += static_cast<char>(std::tolower(c));
    else add();
  }
  add();
  v[0] += 0.25;  // never the zero vector
  for (double& x : v) x *= 3.0;  // deliberately not unit length: clients must normalise
  return v;
}

std::vector<std::string> split_pieces(const std::string& text, std::size_t n) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < text.size()) {
    std::size_t j = std::min(text.size(), i + n);
    while (j < text.size() && (static_cast<unsigned char>(text[j]) & 0xC0) == 0x80) ++j;
    out.push_back(text.substr(i, j - i));
    i = j;
  }
  return out;
}

fake_ollama::fake_ollama() : server_([this](const recorded_request& r, response_writer& w) { handle(r, w); }) {}

void fake_ollama::push_chat(ollama_chat_script s) {
  std::lock_guard lock(mu_);
  queue_.push_back(std::move(s));
}
void fake_ollama::set_default_chat(ollama_chat_script s) {
  std::lock_guard lock(mu_);
  default_ = std::move(s);
}
void fake_ollama::set_chat_responder(chat_responder f) {
  std::lock_guard lock(mu_);
  responder_ = std::move(f);
}
void fake_ollama::set_models(std::vector<std::string> models) {
  std::lock_guard lock(mu_);
  models_ = std::move(models);
}
void fake_ollama::set_thinking_capable(bool b) {
  std::lock_guard lock(mu_);
  thinking_capable_ = b;
}
void fake_ollama::set_tags_status(int status) {
  std::lock_guard lock(mu_);
  tags_status_ = status;
}
void fake_ollama::set_embed_dimension(int d) {
  std::lock_guard lock(mu_);
  embed_dim_ = d;
}


ollama_chat_script fake_ollama::reasoning(const std::string& thinking, const std::string& content) {
  ollama_chat_script s;
  s.thinking = split_pieces(thinking);
  s.content = split_pieces(content);
  return s;
}

ollama_chat_script fake_ollama::answer(const std::string& answer_text) {
  ollama_chat_script s;
  s.content = split_pieces(answer_text, 17);
  return s;
}

bool fake_ollama::installed(const std::string& model) const {
  std::lock_guard lock(mu_);
  for (const auto& m : models_)
    if (m == model || m == model + ":latest") return true;
  return false;
}

void fake_ollama::handle(const recorded_request& r, response_writer& w) {
  if (r.method == "POST" && r.targets("/api/chat")) return chat(r, w);
  if (r.method == "POST" && r.targets("/api/embed")) return embed(r, w);
  if (r.method == "GET" && r.targets("/api/tags")) {
    int status;
    std::vector<std::string> models;
    {
      std::lock_guard lock(mu_);
      status = tags_status_;
      models = models_;
    }
    if (status != 200) {
      w.send(status, "application/json; charset=utf-8", error_json("server busy, please try again"));
      return;
    }
    ojson list = ojson::array();
    for (const auto& m : models) {
      list.push_back({{"name", m},
                      {"model", m},
                      {"modified_at", "2025-05-20T09:41:12.123456789Z"},
                      {"size", 5225388164LL},
                      {"digest", "500a1f067a9f782620b40bee6f7b0c89e17ae61f686b92c24933e4ca4b2b8b41"},
                      {"details",
                       {{"parent_model", ""},
                        {"format", "gguf"},
                        {"family", "qwen3"},
                        {"families", {"qwen3"}},
                        {"parameter_size", "8.2B"},
                        {"quantization_level", "Q4_K_M"}}}});
    }
    w.send(200, "application/json; charset=utf-8", ojson{{"models", list}}.dump());
    return;
  }
  if (r.method == "GET" && (r.target == "/" || r.target.empty())) {
    w.send(200, "text/plain; charset=utf-8", "Ollama is running");
    return;
  }
  w.send(404, "text/plain", "404 page not found");  // Go's default mux answer
}

void fake_ollama::chat(const recorded_request& r, response_writer& w) {
  const auto& j = r.json;
  if (!j.is_object()) {
    w.send(400, "application/json; charset=utf-8", error_json("invalid character 'x' looking for beginning of value"));
    return;
  }
  const std::string model = j.value("model", "");
  if (model.empty()) {
    w.send(400, "application/json; charset=utf-8", error_json("model is required"));
    return;
  }
  if (!installed(model)) {
    w.send(404, "application/json; charset=utf-8",
           error_json("model \"" + model + "\" not found, try pulling it first"));
    return;
  }
  const bool think = j.contains("think") && j["think"].is_boolean() && j["think"].get<bool>();
  ollama_chat_script s;
  {
    std::unique_lock lock(mu_);
    // Checked before a script is taken: the rejected request must not consume the reply.
    if (think && !thinking_capable_) {
      lock.unlock();
      w.send(400, "application/json; charset=utf-8", error_json("\"" + model + "\" does not support thinking"));
      return;
    }
    std::optional<ollama_chat_script> computed;
    if (queue_.empty() && responder_) computed = responder_(r);
    if (!queue_.empty()) {
      s = std::move(queue_.front());
      queue_.pop_front();
    } else if (computed) {
      s = std::move(*computed);
    } else if (default_) {
      s = *default_;
    } else {
      s.status = 500;
      s.error_body = error_json("fake_ollama: no reply scripted for this /api/chat request");
    }
  }
  if (s.status != 200) {
    w.send(s.status, "application/json; charset=utf-8", s.error_body);
    return;
  }
  // Without `think` the model's trace shows up inline, as older servers do.
  std::vector<std::string> thinking = s.thinking, content = s.content;
  if (!think && !thinking.empty()) {
    std::string all;
    for (const auto& t : thinking) all += t;
    thinking.clear();
    content.insert(content.begin(), "<think>" + all + "</think>\n\n");
  }
  const auto final_chunk = [&](const std::string& full_content, const std::string& full_thinking) {
    ojson msg = {{"role", "assistant"}, {"content", full_content}};
    if (!full_thinking.empty()) msg["thinking"] = full_thinking;
    return ojson{{"model", model},
                 {"created_at", created_at()},
                 {"message", msg},
                 {"done_reason", s.done_reason},
                 {"done", true},
                 {"total_duration", 4883583458LL},
                 {"load_duration", 1334875LL},
                 {"prompt_eval_count", s.prompt_eval_count},
                 {"prompt_eval_duration", 342546000LL},
                 {"eval_count", s.eval_count},
                 {"eval_duration", 4535599000LL}};
  };

  const bool stream = !j.contains("stream") || !j["stream"].is_boolean() || j["stream"].get<bool>();
  if (!stream) {
    if (!s.headers_first && s.first_token_delay.count() > 0 && !w.pause(s.first_token_delay)) return;
    if (s.error_mid_stream) {  // before anything was sent the status is still free to change
      w.send(500, "application/json; charset=utf-8", error_json(*s.error_mid_stream));
      return;
    }
    std::string c, t;
    for (const auto& p : content) c += p;
    for (const auto& p : thinking) t += p;
    w.send(200, "application/json; charset=utf-8", final_chunk(c, t).dump());
    return;
  }

  if (s.headers_first && !w.begin_chunked(200, "application/x-ndjson")) return;
  if (s.first_token_delay.count() > 0 && !w.pause(s.first_token_delay)) return;
  if (!s.headers_first && !w.begin_chunked(200, "application/x-ndjson")) return;
  bool first = true;
  const auto line = [&](const ojson& obj) {
    if (!first && s.piece_delay.count() > 0 && !w.pause(s.piece_delay)) return false;
    first = false;
    return w.chunk(obj.dump() + "\n");
  };
  for (const auto& t : thinking) {
    const ojson msg = {{"role", "assistant"}, {"content", ""}, {"thinking", t}};
    if (!line({{"model", model}, {"created_at", created_at()}, {"message", msg}, {"done", false}})) return;
  }
  for (const auto& c : content) {
    const ojson msg = {{"role", "assistant"}, {"content", c}};
    if (!line({{"model", model}, {"created_at", created_at()}, {"message", msg}, {"done", false}})) return;
  }
  if (s.error_mid_stream) {
    // Status stays 200; the stream ends with a line holding only "error".
    w.chunk(error_json(*s.error_mid_stream) + "\n");
    w.end_chunked();
    return;
  }
  if (s.close_before_done) {
    w.close();
    return;
  }
  if (!line(final_chunk("", ""))) return;
  w.end_chunked();
}

void fake_ollama::embed(const recorded_request& r, response_writer& w) {
  const auto& j = r.json;
  const std::string model = j.is_object() ? j.value("model", "") : "";
  if (!installed(model)) {
    w.send(404, "application/json; charset=utf-8",
           error_json("model \"" + model + "\" not found, try pulling it first"));
    return;
  }
  std::vector<std::string> inputs;
  if (j.contains("input") && j["input"].is_string()) inputs.push_back(j["input"].get<std::string>());
  if (j.contains("input") && j["input"].is_array())
    for (const auto& x : j["input"]) inputs.push_back(x.is_string() ? x.get<std::string>() : x.dump());
  int dim;
  {
    std::lock_guard lock(mu_);
    dim = embed_dim_;
  }
  ojson embs = ojson::array();
  long long tokens = 0;
  for (const auto& t : inputs) {
    embs.push_back(fake_embedding(t, dim));
    tokens += static_cast<long long>(t.size() / 4 + 1);
  }
  w.send(200, "application/json; charset=utf-8",
         ojson{{"model", model},
               {"embeddings", embs},
               {"total_duration", 14143917LL},
               {"load_duration", 1019500LL},
               {"prompt_eval_count", tokens}}
             .dump());
}

}  // namespace llmaterial::test
