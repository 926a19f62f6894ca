// `llmaterial eval DATASET`: the paper's ablation over a simulated dataset.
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
#include <unistd.h>

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Left-aligns to `width` display columns, counting UTF-8 code points (✓ is one column, three bytes).
std::string pad(const std::string& s, std::size_t width) {
  std::size_t cols = 0;
  for (unsigned char c : s)
    if ((c & 0xC0) != 0x80) ++cols;
  return cols >= width ? s + " " : s + std::string(width - cols, ' ');
}

}  // namespace

void add_eval_options(CLI::App* cmd, eval_cli& o) {
  cmd->add_option("DATASET_DIR", o.dataset, "a dataset written by `llmaterial simulate` (dataset.json inside)")->required();
  cmd->add_flag("--no-rag", o.no_rag, "only the ablation without the knowledge base");
  cmd->add_flag("--json", o.json, "JSON output");
  add_llm_options(cmd, o.llm);
  add_kb_options(cmd, o.kb);
}

int run_eval(const eval_cli& options) {
  eval_cli o = options;
  if (auto c = load_llm_config(o.llm); !c) return fail_line(c.error());
  const fs::path dir = o.dataset;
  auto text = pipeline::read_text_file(dir / "dataset.json");
  if (!text) return fail_line(text.error());
  json manifest = json::parse(*text, nullptr, false);
  if (manifest.is_discarded() || manifest.value("kind", "") != "llmaterial.dataset" || !manifest.contains("captures")) {
    return fail_line((dir / "dataset.json").string() + ": not an LLMaterial dataset manifest (write one with llmaterial simulate)");
  }
  auto cfg = pipeline::read_config(dir / manifest.value("radar_cfg", "radar.cfg"));
  if (!cfg) return fail_with(cfg.error());
  std::optional<pipeline::capture_data> background;
  if (manifest.contains("background") && manifest["background"].is_string()) {
    auto bg = pipeline::read_capture(dir / manifest["background"].get<std::string>());
    if (!bg) return fail_with(bg.error());
    background = std::move(*bg);
  }
  pipeline::measure_options measure;
  if (manifest.contains("layout") && manifest["layout"].is_object()) {
    measure.layout.lanes = pipeline::lane_layout_from_string(manifest["layout"].value("lanes", "raw"));
    measure.layout.iq = pipeline::iq_order_from_string(manifest["layout"].value("iq", ""));
  }

  // Calibrate once with the dataset's sphere (conventions.md: K from a metal sphere).
  std::optional<dsp::calibration> calibration;
  if (manifest.contains("calibration") && manifest["calibration"].is_object()) {
    auto sphere = pipeline::read_capture(dir / manifest["calibration"].value("capture", "calibration/sphere.bin"));
    if (!sphere) return fail_with(sphere.error());
    auto cal = pipeline::calibrate(*cfg, *sphere, background ? &*background : nullptr, measure,
                                   manifest["calibration"].value("sphere_diameter_m", 0.063));
    if (!cal) return fail_line("calibration: " + cal.error().text());
    calibration = std::move(*cal);
  }

  std::optional<pipeline::knowledge_base> kb;
  if (!o.no_rag) {
    auto k = open_kb(to_kb_options(o.kb, o.llm));
    if (!k) return fail_with(k.error());
    kb = std::move(*k);
  }
  const auto reason = llm::make_reasoner(to_llm_settings(o.llm));
  pipeline::identify_options io;
  io.retrieval.k = o.kb.top_k;

  struct row {
    std::string name, truth_material, truth_category;
    std::optional<rag::identification> with_rag, without_rag;
    std::string error;
  };
  std::vector<row> rows;
  for (const auto& c : manifest["captures"]) {
    row r;
    r.name = c.value("name", "?");
    r.truth_material = c.value("material", "?");
    r.truth_category = c.value("category", "unknown");
    pipeline::analyze_options req;
    req.measure = measure;
    req.background = background ? &*background : nullptr;
    req.calibration = calibration;
    req.calibration_name = "the dataset's sphere";
    if (c.contains("geometry") && c["geometry"].is_string() && !c["geometry"].get<std::string>().empty()) {
      auto g = pipeline::geometry_from_text_or_file((dir / c["geometry"].get<std::string>()).string());
      if (!g) return fail_line(g.error());
      req.geometry = *g;
    }
    auto capture = pipeline::read_capture(dir / c.value("capture", ""));
    if (!capture) {
      r.error = capture.error().text();
      rows.push_back(std::move(r));
      continue;
    }
    auto a = pipeline::analyze(*cfg, *capture, req);
    if (!a) {
      r.error = a.error().text();
      rows.push_back(std::move(r));
      continue;
    }
    io.rag = false;
    auto without = pipeline::identify(*a, nullptr, io, reason);
    if (without) r.without_rag = without->id;
    if (kb) {
      io.rag = true;
      auto with = pipeline::identify(*a, &*kb, io, reason);
      if (with) r.with_rag = with->id;
      else r.error = with.error().text();
    }
    rows.push_back(std::move(r));
  }

  auto correct = [](const row& r, const std::optional<rag::identification>& id) {
    return id && id->category == r.truth_category;
  };
  int n = 0, ok_rag = 0, ok_plain = 0;
  std::map<std::string, std::map<std::string, int>> conf_rag, conf_plain;
  for (const auto& r : rows) {
    ++n;
    if (correct(r, r.with_rag)) ++ok_rag;
    if (correct(r, r.without_rag)) ++ok_plain;
    if (r.with_rag) ++conf_rag[r.truth_category][r.with_rag->category];
    if (r.without_rag) ++conf_plain[r.truth_category][r.without_rag->category];
  }

  if (o.json) {
    json out{{"dataset", dir.string()}, {"objects", n}, {"backend", o.llm.llm}};
    json items = json::array();
    for (const auto& r : rows) {
      json it{{"name", r.name}, {"truth", {{"material", r.truth_material}, {"category", r.truth_category}}}};
      if (r.without_rag) it["without_rag"] = {{"material", r.without_rag->material}, {"category", r.without_rag->category},
                                              {"confidence", r.without_rag->confidence}, {"correct", correct(r, r.without_rag)}};
      if (r.with_rag) it["with_rag"] = {{"material", r.with_rag->material}, {"category", r.with_rag->category},
                                        {"confidence", r.with_rag->confidence}, {"correct", correct(r, r.with_rag)}};
      if (!r.error.empty()) it["error"] = r.error;
      items.push_back(it);
    }
    out["items"] = items;
    out["accuracy"] = {{"without_rag", n ? static_cast<double>(ok_plain) / n : 0.0}};
    if (!o.no_rag) out["accuracy"]["with_rag"] = n ? static_cast<double>(ok_rag) / n : 0.0;
    out["confusion"] = {{"without_rag", conf_plain}};
    if (!o.no_rag) out["confusion"]["with_rag"] = conf_rag;
    std::cout << out.dump(2) << "\n";
    return 0;
  }

  std::cout << "Ablation on " << dir.string() << " (" << n << " objects, reasoner " << o.llm.llm << "; correct = category)\n\n";
  std::cout << pad("object", 16) << pad("truth", 28) << pad("without RAG", 34);
  if (!o.no_rag) std::cout << "with RAG";
  std::cout << "\n";
  auto cell = [&](const row& r, const std::optional<rag::identification>& id) {
    if (!id) return std::string("error");
    return std::string(correct(r, id) ? "✓ " : "✗ ") + id->material + " (" + id->category + ")";
  };
  for (const auto& r : rows) {
    std::cout << pad(r.name, 16) << pad(r.truth_material + " (" + r.truth_category + ")", 28) << pad(cell(r, r.without_rag), 34);
    if (!o.no_rag) std::cout << cell(r, r.with_rag);
    std::cout << "\n";
    if (!r.error.empty()) std::cout << "    error: " << r.error << "\n";
  }
  std::cout << "\naccuracy without RAG: " << ok_plain << "/" << n;
  if (!o.no_rag) std::cout << "   with RAG: " << ok_rag << "/" << n;
  std::cout << "\n";
  auto print_conf = [&](const char* title, const std::map<std::string, std::map<std::string, int>>& m) {
    std::set<std::string> cols;
    for (const auto& [t, row_map] : m)
      for (const auto& [p, k] : row_map) cols.insert(p);
    std::cout << "\nconfusion " << title << " (rows truth, columns predicted)\n" << std::setw(12) << "";
    for (const auto& c : cols) std::cout << std::setw(11) << c;
    std::cout << "\n";
    for (const auto& [t, row_map] : m) {
      std::cout << std::setw(12) << t;
      for (const auto& c : cols) {
        auto it = row_map.find(c);
        std::cout << std::setw(11) << (it == row_map.end() ? 0 : it->second);
      }
      std::cout << "\n";
    }
  };
  print_conf("without RAG", conf_plain);
  if (!o.no_rag) print_conf("with RAG", conf_rag);
  return 0;
}

}  // namespace llmaterial::cli
