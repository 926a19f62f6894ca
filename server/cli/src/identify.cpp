// `llmaterial identify`: measure the object and name its material (retrieval + reasoning).
#include <CLI/CLI.hpp>

#include <iostream>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/pipeline/contract_json.hpp"

namespace llmaterial::cli {

void add_identify_options(CLI::App* cmd, identify_cli& o) {
  add_analyze_options(cmd, o.analyze);
  cmd->add_flag("--no-rag", o.no_rag, "reason without the knowledge base (the paper's ablation)");
  cmd->add_flag("--json", o.analyze.json, "print the contract JSON");
  add_llm_options(cmd, o.llm);
  add_kb_options(cmd, o.kb);
}

int run_identify(identify_cli o) {
  if (auto c = load_llm_config(o.llm); !c) return fail_line(c.error());
  auto a = load_analyze_inputs(o.analyze);
  if (!a) return fail_with(a.error());
  auto measured = analyze_from(*a);
  if (!measured) return fail_with(measured.error());
  std::optional<pipeline::knowledge_base> kb;
  if (!o.no_rag) {
    auto k = open_kb(to_kb_options(o.kb, o.llm));
    if (!k) return fail_with(k.error());
    kb = std::move(*k);
  }
  pipeline::identify_options io;
  io.rag = !o.no_rag;
  io.retrieval.k = o.kb.top_k;
  const auto settings = to_llm_settings(o.llm);
  auto r = pipeline::identify(*measured, kb ? &*kb : nullptr, io, llm::make_reasoner(settings));
  if (!r) return fail_with(r.error());
  if (o.analyze.json) {
    nlohmann::json j = pipeline::analysis_to_json(*measured);
    j["identification"] = pipeline::identification_to_json(*r);
    std::cout << j.dump(2) << "\n";
  } else {
    std::cout << pipeline::format_table(*measured) << pipeline::format_identification(*r);
  }
  return 0;
}

}  // namespace llmaterial::cli
