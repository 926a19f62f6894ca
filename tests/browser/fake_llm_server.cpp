// A stand-alone fake Ollama for tests that run outside a gtest binary (the browser tests): the
// fake_ollama double of tests/doubles on 127.0.0.1:<ephemeral>, answering every /api/chat the way
// a thinking model does, byte for byte in Ollama's NDJSON wire format (peers.md B.1):
//   - the reasoning pass (no "format"): `message.thinking` pieces, then a short content line;
//   - the answer pass ("format" set): the JSON verdict, citing the first two chunk ids the prompt
//     allowed ("only from: 12, 15, …"), or none when it allowed none.
// Pieces are spaced by --piece-delay-ms so that a client sees the stream arrive.
//
//   fake_llm_server [--material M] [--category C] [--confidence X] [--piece-delay-ms N] [--watch-stdin 1]
//
// Prints "listening on http://127.0.0.1:PORT" on stdout once it accepts; runs until SIGINT/SIGTERM,
// or with --watch-stdin 1 also until its standard input closes (a parent holding a pipe to it that
// dies takes it along).
#include <csignal>
#include <cstdlib>
#include <iostream>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include <unistd.h>

#include "fake_ollama.hpp"

namespace {

std::vector<long long> allowed_ids(const llmaterial::test::recorded_request& r) {
  std::vector<long long> ids;
  if (!r.json.is_object() || !r.json.contains("messages") || !r.json["messages"].is_array()) return ids;
  static const std::regex only_from(R"(only from: ([0-9, ]+))");
  for (const auto& m : r.json["messages"]) {
    if (!m.is_object() || !m.contains("content") || !m["content"].is_string()) continue;
    const std::string text = m["content"].get<std::string>();
    std::smatch match;
    if (!std::regex_search(text, match, only_from)) continue;
    ids.clear();
    static const std::regex number(R"([0-9]+)");
    const std::string list = match[1].str();
    for (auto it = std::sregex_iterator(list.begin(), list.end(), number); it != std::sregex_iterator(); ++it)
      ids.push_back(std::stoll(it->str()));
  }
  return ids;
}

std::vector<long long> offered_ids(const llmaterial::test::recorded_request& r) {
  std::vector<long long> ids;
  if (!r.json.is_object() || !r.json.contains("messages") || !r.json["messages"].is_array()) return ids;
  static const std::regex block(R"(\n\[chunk ([0-9]+)\] \()");
  for (const auto& m : r.json["messages"]) {
    if (!m.is_object() || !m.contains("content") || !m["content"].is_string()) continue;
    const std::string text = m["content"].get<std::string>();
    for (auto it = std::sregex_iterator(text.begin(), text.end(), block); it != std::sregex_iterator(); ++it)
      ids.push_back(std::stoll((*it)[1].str()));
  }
  return ids;
}

}  // namespace

int main(int argc, char** argv) {
  std::string material = "soda-lime glass", category = "glass";
  double confidence = 0.72;
  int delay_ms = 40;
  bool watch_stdin = false;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--material") material = v;
    else if (k == "--category") category = v;
    else if (k == "--confidence") confidence = std::atof(v.c_str());
    else if (k == "--piece-delay-ms") delay_ms = std::atoi(v.c_str());
    else if (k == "--watch-stdin") watch_stdin = v == "1";
    else {
      std::cerr << "fake_llm_server: unknown option " << k << "\n";
      return 2;
    }
  }

  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);  // before any thread starts: only sigwait sees them

  llmaterial::test::fake_ollama server;
  server.set_chat_responder([&](const llmaterial::test::recorded_request& r) {
    using llmaterial::test::fake_ollama;
    llmaterial::test::ollama_chat_script s;
    if (r.json.is_object() && r.json.contains("format")) {
      const auto ids = allowed_ids(r);
      std::vector<long long> cited(ids.begin(), ids.begin() + std::min<std::size_t>(2, ids.size()));
      std::vector<std::string> steps = {"1. The measured relative permittivity overlaps the range the passages give for " +
                                        material + (cited.empty() ? "." : " [chunk " + std::to_string(cited[0]) + "].")};
      if (cited.size() > 1) steps.push_back("2. A second source agrees [chunk " + std::to_string(cited[1]) + "].");
      const nlohmann::json answer = {{"material", material},
                                     {"category", category},
                                     {"confidence", confidence},
                                     {"candidates", {{{"material", material}, {"category", category}, {"score", confidence}}}},
                                     {"reasoning", steps},
                                     {"cited_chunk_ids", cited}};
      s = fake_ollama::answer(answer.dump());
    } else {
      const auto ids = offered_ids(r);
      std::string trace = "Let me compare the measured Fresnel coefficient and permittivity with the passages. ";
      if (!ids.empty()) trace += "Passage [chunk " + std::to_string(ids.front()) + "] gives a permittivity range. ";
      trace += "The values fit **" + material + "** best; metals would show a coefficient near 1.";
      s = fake_ollama::reasoning(trace, "The measurement points to " + material + ".");
    }
    s.piece_delay = std::chrono::milliseconds(delay_ms);
    return s;
  });

  std::cout << "listening on " << server.base_url() << std::endl;

  // Standard input closing (the parent died or closed the pipe) ends the server too.
  if (watch_stdin) {
    std::thread([] {
      char buf[256];
      while (::read(STDIN_FILENO, buf, sizeof buf) > 0) {
      }
      ::kill(::getpid(), SIGTERM);
    }).detach();
  }

  int sig = 0;
  sigwait(&set, &sig);
  server.stop();
  return 0;
}
