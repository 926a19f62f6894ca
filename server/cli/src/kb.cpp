// `llmaterial kb add|list|remove|search|reindex`.
#include <CLI/CLI.hpp>

#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string shorten(std::string s, std::size_t n) {
  for (auto& c : s)
    if (c == '\n') c = ' ';
  if (s.size() > n) s = s.substr(0, n - 3) + "...";
  return s;
}

}  // namespace

std::vector<CLI::App*> add_kb_commands(CLI::App* kb, kb_command_cli& o) {
  kb->require_subcommand(1);
  auto* add = kb->add_subcommand("add", "add PDF, Markdown or text files (re-adding an unchanged file is a no-op)");
  add->add_option("FILES", o.files, "files to add")->required();
  auto* list = kb->add_subcommand("list", "list the documents");
  auto* remove = kb->add_subcommand("remove", "remove a document by id or name");
  remove->add_option("DOCUMENT", o.remove, "document id or name")->required();
  auto* search = kb->add_subcommand("search", "hybrid (BM25 + vector, + fact index with --fresnel) search");
  search->add_option("QUERY", o.query, "search text")->required();
  search->add_option("--fresnel", o.fresnel, "a measured Fresnel coefficient: also rank chunks whose stated facts predict it")
      ->check(CLI::Range(0.0, 1.0))->check(finite_number(0, 1));
  search->add_option("--fresnel-sigma", o.fresnel_sigma, "its 1-sigma uncertainty")->capture_default_str()->check(CLI::Range(1e-4, 1.0));
  auto* reindex = kb->add_subcommand("reindex", "re-embed every chunk with the current embedder");
  for (auto* c : {add, list, remove, search, reindex}) {
    add_kb_options(c, o.kb);
    c->add_option("--ollama-url", o.endpoints.ollama_url, "Ollama server (for --embedder ollama)");
    c->add_option("--openai-url", o.endpoints.openai_url, "OpenAI-compatible server (for --embedder openai)");
    c->add_flag("--json", o.json, "JSON output");
  }
  return {add, list, remove, search, reindex};
}

int run_kb(const std::vector<CLI::App*>& cmds, const kb_command_cli& o) {
  auto kb = open_kb(to_kb_options(o.kb, o.endpoints));
  if (!kb) return fail_with(kb.error());
  for (const auto& w : kb->warnings) std::cerr << "warning: " << w << "\n";
  if (*cmds[0]) {  // add
    int failures = 0;
    json out = json::array();
    for (const auto& f : o.files) {
      auto bytes = pipeline::read_file_bytes(f);
      if (!bytes) {
        fail_line(bytes.error());
        ++failures;
        continue;
      }
      auto r = pipeline::add_document(*kb, *bytes, fs::path(f).filename().string());
      if (!r) {
        // One bad file must not lose the others: report it and go on.
        fail_line(pipeline::error{r.error().kind, r.error().message, f}.text());
        ++failures;
        continue;
      }
      const char* what = r->result == rag::ingest_report::outcome::added      ? "added"
                         : r->result == rag::ingest_report::outcome::replaced ? "replaced"
                                                                              : "unchanged";
      if (o.json) {
        out.push_back({{"id", r->document.id}, {"name", r->document.name}, {"result", what}, {"pages", r->document.pages},
                       {"chunks", r->document.chunks}, {"warnings", r->warnings}});
      } else {
        std::cout << what << ": " << r->document.name << " (id " << r->document.id << ", " << r->document.pages << " pages, "
                  << r->document.chunks << " chunks)\n";
        for (const auto& w : r->warnings) std::cout << "  warning: " << w << "\n";
      }
    }
    if (o.json) std::cout << out.dump(2) << "\n";
    return failures ? 2 : 0;
  }
  if (*cmds[1]) {  // list
    auto docs = kb->store.list_documents();
    if (!docs) return fail_line(docs.error().message);
    json out = json::array();
    for (const auto& d : *docs) {
      if (o.json) {
        out.push_back({{"id", d.id}, {"name", d.name}, {"title", d.title}, {"format", d.format}, {"pages", d.pages},
                       {"chunks", d.chunks}, {"builtin", d.builtin}, {"added_utc", d.added_utc}});
      } else {
        std::cout << std::setw(4) << d.id << "  " << std::left << std::setw(36) << d.name << std::right << std::setw(4)
                  << d.chunks << " chunks  " << (d.builtin ? "built-in" : d.format) << "  " << d.title << "\n";
      }
    }
    if (o.json) std::cout << out.dump(2) << "\n";
    return 0;
  }
  if (*cmds[2]) {  // remove
    long long id = 0;
    bool numeric = !o.remove.empty() && o.remove.find_first_not_of("0123456789") == std::string::npos;
    if (numeric) {
      id = std::stoll(o.remove);
    } else {
      auto d = kb->store.find_document(o.remove);
      if (!d) return fail_line(d.error().message);
      if (!*d) return fail_line("no document named '" + o.remove + "' in " + kb->path.string() + " (see llmaterial kb list)");
      id = (*d)->id;
    }
    auto r = kb->store.remove_document(id);
    if (!r) return fail_line(r.error().message);
    std::cout << "removed document " << id << "\n";
    return 0;
  }
  if (*cmds[3]) {  // search
    rag::retrieval_options ro;
    ro.k = o.kb.top_k;
    std::optional<rag::reflection_target> target;
    if (o.fresnel >= 0) target = rag::reflection_target{o.fresnel, o.fresnel_sigma, o.fresnel_sigma};
    auto hits = rag::hybrid_search(kb->store, *kb->embedder, o.query, target, ro);
    if (!hits) return fail_line(hits.error().message);
    json out = json::array();
    for (const auto& h : *hits) {
      if (o.json) {
        out.push_back(pipeline::hit_to_json(h, true));
      } else {
        std::cout << "[chunk " << h.chunk.id << "] " << h.chunk.document << " p." << h.passage.page << "  score "
                  << std::setprecision(3) << h.score;
        if (h.fact_rank) std::cout << "  (fact #" << *h.fact_rank << ": " << h.fact_material << ")";
        std::cout << "\n    " << shorten(h.passage.text, 400) << "\n";
      }
    }
    if (o.json) std::cout << out.dump(2) << "\n";
    return 0;
  }
  if (*cmds[4]) {  // reindex
    auto n = kb->store.reindex(*kb->embedder);
    if (!n) return fail_line(n.error().message);
    std::cout << "re-embedded " << *n << " chunks with " << kb->embedder->model() << "\n";
    return 0;
  }
  return 0;
}

}  // namespace llmaterial::cli
