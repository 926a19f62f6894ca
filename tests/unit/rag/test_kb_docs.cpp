// The shipped knowledge documents (kb_docs/*.md): they parse as Markdown, name categories, cite
// sources, and the built-in reasoner's fact extractor reads plausible facts from their chunks. Then
// the reasoner end to end on them: the paper preset's seven measured objects through the real
// store, query and retrieval, with and without RAG, and a document uploaded beside them (open set).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "../../../rag/src/fact_extraction.hpp"
#include "llmaterial/rag/document.hpp"
#include "llmaterial/rag/embedder.hpp"
#include "llmaterial/rag/identification.hpp"
#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/rag/store.hpp"

namespace fs = std::filesystem;
using namespace llmaterial::rag;
using llmaterial::rag::detail::material_fact;

namespace {

struct kb_file {
  std::string name;
  std::string text;
};

std::vector<kb_file> shipped_docs() {
  std::vector<kb_file> out;
  for (const auto& e : fs::directory_iterator(fs::path(LLMATERIAL_SOURCE_DIR) / "kb_docs")) {
    if (e.path().extension() != ".md") continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    out.push_back({e.path().filename().string(), ss.str()});
  }
  std::sort(out.begin(), out.end(), [](const kb_file& a, const kb_file& b) { return a.name < b.name; });
  return out;
}

std::span<const std::byte> bytes(const std::string& s) { return {reinterpret_cast<const std::byte*>(s.data()), s.size()}; }

std::vector<material_fact> facts_of_chunks(const std::vector<kb_file>& docs) {
  std::vector<material_fact> all;
  for (const auto& d : docs) {
    auto parsed = parse_document(bytes(d.text), d.name);
    if (!parsed) continue;
    for (const auto& c : chunk_document(*parsed)) {
      auto f = detail::extract_facts(c.text);
      all.insert(all.end(), f.begin(), f.end());
    }
  }
  return all;
}

bool is_shipped_category(const std::string& c) {
  return c.empty() || (is_category(c) && c != "unknown");
}

// The seven objects of the paper preset as `llmaterial demo --json` measured them (parameters,
// intervals, flags and the geometry hint; truth removed). Thin walls put their ε_r far from the
// bulk values: the glass cup reads 21.6, the ceramics 16–17, the glass bottle 2.7, PET 4.0.
struct paper_object {
  const char* name;
  const char* category;
  const char* analysis;
};

const paper_object paper_objects[] = {
    {"metal_bottle", "metal", R"({"capture":{"geometry":{"height_m":0.2,"radius_m":0.033,"shape":"cylinder"}},"parameters":{"angle_deg":-25.268,"fresnel_coefficient":0.99424,"range_m":0.80226,"rcs_m2":0.091937,"reflection_coefficient":5.7083,"relative_permittivity":null,"snr_db":74.815,"velocity_mps":0.0},"uncertainty":{"angle_deg":[-25.269,-25.268],"fresnel_coefficient":[0.93624,1.0],"range_m":[0.80226,0.80226],"rcs_m2":[0.091277,0.092602],"reflection_coefficient":[5.6673,5.7496],"relative_permittivity":null,"snr_db":[74.793,74.838],"velocity_mps":[-1.1433e-05,1.1433e-05]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":true,"fov_edge":false,"incidence_deg":0.0,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
    {"metal_box", "metal", R"({"capture":{"geometry":{"depth_m":0.06,"height_m":0.08,"shape":"box","width_m":0.12}},"parameters":{"angle_deg":0.49614,"fresnel_coefficient":0.98517,"range_m":1.0,"rcs_m2":4.6148,"reflection_coefficient":229.87,"relative_permittivity":null,"snr_db":87.994,"velocity_mps":0.0},"uncertainty":{"angle_deg":[0.49603,0.49624],"fresnel_coefficient":[0.9277,1.0],"range_m":[1.0,1.0],"rcs_m2":[4.5815,4.6484],"reflection_coefficient":[228.2,231.54],"relative_permittivity":null,"snr_db":[87.971,88.017],"velocity_mps":[-2.5074e-06,2.5074e-06]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":true,"fov_edge":false,"incidence_deg":0.49614,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
    {"glass_bottle", "glass", R"({"capture":{"geometry":{"height_m":0.22,"radius_m":0.035,"shape":"cylinder"}},"parameters":{"angle_deg":-5.2093,"fresnel_coefficient":0.2461,"range_m":1.1972,"rcs_m2":0.0068869,"reflection_coefficient":0.28653,"relative_permittivity":2.732,"snr_db":56.606,"velocity_mps":0.0},"uncertainty":{"angle_deg":[-5.2133,-5.2054],"fresnel_coefficient":[0.23174,0.26135],"range_m":[1.1972,1.1973],"rcs_m2":[0.0068363,0.0069378],"reflection_coefficient":[0.28442,0.28865],"relative_permittivity":[2.5705,2.916],"snr_db":[56.582,56.629],"velocity_mps":[-9.3034e-05,9.3034e-05]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":false,"fov_edge":false,"incidence_deg":0.0,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
    {"glass_cup", "glass", R"({"capture":{"geometry":{"height_m":0.1,"radius_m":0.04,"shape":"cylinder"}},"parameters":{"angle_deg":4.6478,"fresnel_coefficient":0.6462,"range_m":0.70138,"rcs_m2":0.028001,"reflection_coefficient":1.9886,"relative_permittivity":21.65,"snr_db":71.987,"velocity_mps":0.0},"uncertainty":{"angle_deg":[4.6472,4.6485],"fresnel_coefficient":[0.60849,0.68624],"range_m":[0.70138,0.70139],"rcs_m2":[0.027785,0.02822],"reflection_coefficient":[1.9732,2.0041],"relative_permittivity":[16.879,28.884],"snr_db":[71.961,72.013],"velocity_mps":[-1.5834e-05,1.5834e-05]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":false,"fov_edge":false,"incidence_deg":0.0,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
    {"ceramic_cup", "ceramic", R"({"capture":{"geometry":{"height_m":0.09,"radius_m":0.04,"shape":"cylinder"}},"parameters":{"angle_deg":-12.266,"fresnel_coefficient":0.61095,"range_m":0.90477,"rcs_m2":0.068255,"reflection_coefficient":3.7577,"relative_permittivity":17.145,"snr_db":71.433,"velocity_mps":0.0},"uncertainty":{"angle_deg":[-12.266,-12.265],"fresnel_coefficient":[0.57531,0.64879],"range_m":[0.90477,0.90478],"rcs_m2":[0.067781,0.068731],"reflection_coefficient":[3.7317,3.784],"relative_permittivity":[13.759,22.039],"snr_db":[71.412,71.454],"velocity_mps":[-1.6877e-05,1.6877e-05]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":false,"fov_edge":false,"incidence_deg":0.0,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
    {"ceramic_mug", "ceramic", R"({"capture":{"geometry":{"height_m":0.1,"radius_m":0.045,"shape":"cylinder"}},"parameters":{"angle_deg":27.797,"fresnel_coefficient":0.59769,"range_m":1.1032,"rcs_m2":0.089849,"reflection_coefficient":4.057,"relative_permittivity":15.771,"snr_db":69.183,"velocity_mps":0.0},"uncertainty":{"angle_deg":[27.796,27.798],"fresnel_coefficient":[0.56282,0.63472],"range_m":[1.1032,1.1032],"rcs_m2":[0.089175,0.090529],"reflection_coefficient":[4.0266,4.0877],"relative_permittivity":[12.779,20.028],"snr_db":[69.158,69.207],"velocity_mps":[-2.1868e-05,2.1868e-05]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":false,"fov_edge":false,"incidence_deg":0.0,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
    {"plastic_bottle", "plastic", R"({"capture":{"geometry":{"height_m":0.21,"radius_m":0.033,"shape":"cylinder"}},"parameters":{"angle_deg":9.8191,"fresnel_coefficient":0.33304,"range_m":1.3997,"rcs_m2":0.017061,"reflection_coefficient":0.60716,"relative_permittivity":3.9947,"snr_db":57.832,"velocity_mps":0.0},"uncertainty":{"angle_deg":[9.8157,9.8225],"fresnel_coefficient":[0.31361,0.35368],"range_m":[1.3997,1.3997],"rcs_m2":[0.016931,0.017193],"reflection_coefficient":[0.60252,0.61184],"relative_permittivity":[3.6625,4.3866],"snr_db":[57.806,57.857],"velocity_mps":[-8.0791e-05,8.0791e-05]},"flags":{"adc_clipping":false,"calibrated":true,"conductor_like":false,"fov_edge":false,"incidence_deg":0.0,"incidence_outside_model":false,"low_confidence":false,"low_snr":false,"near_field":true,"normalization":"geometry"}})"},
};

knowledge_store shipped_store(embedder& emb) {
  auto store = knowledge_store::open(":memory:");
  EXPECT_TRUE(store) << store.error().message;
  for (const auto& d : shipped_docs()) {
    auto r = store->add_document(bytes(d.text), d.name, emb, true);
    EXPECT_TRUE(r) << d.name << ": " << r.error().message;
  }
  return std::move(*store);
}

std::vector<hit> every_chunk(const knowledge_store& store) {
  std::vector<hit> out;
  for (long long id = 1, found = 0; found < store.chunk_count() && id < 100000; ++id) {
    auto c = store.get_chunk(id);
    if (!c) continue;
    ++found;
    out.push_back({*c, 0.0, std::nullopt, std::nullopt, std::nullopt, std::nullopt});
  }
  return out;
}

std::string steps(const identification& id) {
  std::string s;
  for (const auto& r : id.reasoning) s += "  " + r + "\n";
  return s;
}

}  // namespace

TEST(KbDocs, AtLeastEightMarkdownDocumentsWithTitlesAndSources) {
  const auto docs = shipped_docs();
  ASSERT_GE(docs.size(), 8u);
  for (const auto& d : docs) {
    SCOPED_TRACE(d.name);
    auto parsed = parse_document(bytes(d.text), d.name);
    ASSERT_TRUE(parsed) << parsed.error().message;
    EXPECT_EQ(parsed->format, document_format::markdown);
    EXPECT_EQ(d.text.rfind("# ", 0), 0u) << "starts with a title heading";
    EXPECT_FALSE(parsed->title.empty());
    EXPECT_GE(chunk_document(*parsed).size(), 2u);
    const bool cites = d.text.find("## Sources") != std::string::npos || d.text.find("source") != std::string::npos;
    EXPECT_TRUE(cites) << "every document says where its numbers come from";
  }
}

TEST(KbDocs, EveryDocumentNamesCategories) {
  for (const auto& d : shipped_docs()) {
    std::string lower = d.text;
    std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
    int named = 0;
    for (const char* c : categories)
      if (std::string(c) != "unknown" && lower.find(c) != std::string::npos) ++named;
    EXPECT_GE(named, 2) << d.name;
  }
}

TEST(KbDocs, FactExtractorReadsPlausibleFactsFromTheChunks) {
  const auto facts = facts_of_chunks(shipped_docs());
  std::size_t with_permittivity = 0, conductors = 0, containers = 0, examples = 0;
  std::set<std::string> cats;
  for (const auto& f : facts) {
    SCOPED_TRACE(f.material + " | " + f.evidence);
    EXPECT_FALSE(f.key.empty());
    EXPECT_TRUE(is_shipped_category(f.category)) << f.category;
    if (!f.category.empty()) cats.insert(f.category);
    if (f.eps) {
      ++with_permittivity;
      EXPECT_GE(f.eps->lo, 1.0);
      EXPECT_LE(f.eps->hi, 100.0);
      EXPECT_LE(f.eps->lo, f.eps->hi);
    }
    if (f.apparent) {
      EXPECT_GE(f.apparent->lo, 1.0);
      EXPECT_LE(f.apparent->hi, 100.0);
    }
    if (f.rho) {
      EXPECT_GE(f.rho->lo, 0.0);
      EXPECT_LE(f.rho->hi, 1.0);
    }
    if (f.tan_delta) {
      EXPECT_LT(f.tan_delta->hi, 1.0);
    }
    if (f.conductor) ++conductors;
    if (f.is_container()) {
      ++containers;
      EXPECT_TRUE(f.diameter_cm && f.height_cm);
      EXPECT_GT(f.wall_mm->lo, 0.05);
      EXPECT_LT(f.wall_mm->hi, 10.0);
    }
    if (f.thin_wall_example) ++examples;
  }
  EXPECT_GE(facts.size(), 150u);
  EXPECT_GE(with_permittivity, 100u);
  EXPECT_GE(conductors, 8u);
  EXPECT_GE(containers, 9u);
  EXPECT_GE(examples, 10u) << "the slab examples are recognised as walls, not bulk values";
  for (const char* c : categories)
    if (std::string(c) != "unknown") {
      EXPECT_TRUE(cats.count(c)) << "no fact of category " << c;
    }
}

TEST(KbDocs, KeyPhysicsIsStatedSoTheReasonerCanUseIt) {
  const auto facts = facts_of_chunks(shipped_docs());
  auto any = [&](auto pred) { return std::any_of(facts.begin(), facts.end(), pred); };
  EXPECT_TRUE(any([](const material_fact& f) {
    return f.key == "water" && f.apparent && f.apparent->lo >= 25 && f.apparent->hi <= 36;
  })) << "water's apparent permittivity ≈ 30";
  EXPECT_TRUE(any([](const material_fact& f) {
    return f.key == "human skin" && f.apparent && f.apparent->lo >= 15 && f.apparent->hi <= 21;
  })) << "skin's apparent permittivity ≈ 18";
  EXPECT_TRUE(any([](const material_fact& f) { return f.key == "aluminium" && f.conductor && f.category == "metal"; }));
  EXPECT_TRUE(any([](const material_fact& f) { return f.key == "porcelain" && f.eps && f.uncertain; }))
      << "porcelain's 5–7 is RECALL and marked so";
  EXPECT_TRUE(any([](const material_fact& f) {
    return f.key == "soda-lime glass" && f.eps && f.eps->lo >= 6.2 && f.eps->hi <= 7.1;
  }));
  EXPECT_TRUE(any([](const material_fact& f) { return f.key == "ptfe" && f.eps && std::abs(f.eps->lo - 2.05) < 1e-9; }));
}

TEST(KbDocs, PaperPresetEndToEndWithAndWithoutRag) {
  auto emb = make_builtin_embedder();
  auto store = shipped_store(*emb);
  const auto all = every_chunk(store);
  int with_rag = 0, with_all = 0, without = 0;
  std::string report;
  for (const auto& o : paper_objects) {
    SCOPED_TRACE(o.name);
    const auto m = measurement_from_analysis_json(nlohmann::json::parse(o.analysis));
    auto hits = hybrid_search(store, *emb, build_query(m));
    ASSERT_TRUE(hits) << hits.error().message;
    const auto id = builtin_identify(m, *hits, true);
    const auto id_all = builtin_identify(m, all, true);
    const auto plain = builtin_identify(m, {}, false);
    with_rag += id.category == o.category;
    with_all += id_all.category == o.category;
    without += plain.category == o.category;
    report += std::string("  ") + o.name + " (" + o.category + "): " + id.material + " (" + id.category + ", " +
              std::to_string(id.confidence).substr(0, 4) + "); all chunks: " + id_all.material + " (" +
              id_all.category + "); no RAG: " + plain.material + "\n";

    EXPECT_FALSE(id.citations.empty()) << steps(id);
    EXPECT_FALSE(id.reasoning.empty());
    // What physics and the documents can honestly decide:
    const std::string cat(o.category);
    if (cat == "metal") {
      EXPECT_EQ(id.category, "metal") << steps(id);
      EXPECT_EQ(plain.category, "metal");
    } else {
      EXPECT_EQ(plain.category, "unknown") << "without documents a dielectric cannot be named";
      EXPECT_LT(id.confidence, 0.8) << "thin walls make every dielectric verdict here tentative\n" << steps(id);
    }
    if (cat == "plastic") {
      EXPECT_EQ(id.category, "plastic") << steps(id);
    }
    if (std::string(o.name).find("cup") != std::string::npos || std::string(o.name).find("mug") != std::string::npos) {
      // A cup-sized cylinder reading ε_app 16–22 is a glass or ceramic wall at resonance; the two
      // are not separable (glass cup and ceramic cup give overlapping Γ_f intervals).
      EXPECT_TRUE(id.category == "glass" || id.category == "ceramic") << steps(id);
      EXPECT_NE(steps(id).find("slab resonance"), std::string::npos) << steps(id);
    }
    if (std::string(o.name) == "glass_bottle") {
      EXPECT_TRUE(id.category == "glass" || id.category == "plastic") << "reads like a plastic: " << steps(id);
    }
  }
  std::cout << "[paper preset, builtin reasoner] with RAG (k=6) " << with_rag << "/7, with every chunk " << with_all
            << "/7, without RAG " << without << "/7\n"
            << report;
  EXPECT_EQ(without, 2) << "the paper's ablation: without the knowledge base only the metals";
  EXPECT_GE(with_rag, 5);
}

TEST(KbDocs, OpenSetUploadBesideTheShippedDocuments) {
  auto emb = make_builtin_embedder();
  auto store = shipped_store(*emb);
  measurement m;
  const auto g = [](double e) { return (std::sqrt(e) - 1) / (std::sqrt(e) + 1); };
  m.relative_permittivity = measured_value{24, 21, 28};
  m.fresnel_coefficient = measured_value{g(24), g(21), g(28)};
  m.normalization = "geometry";
  m.calibrated = true;
  m.geometry = geometry_hint_from_json({{"shape", "box"}, {"width_m", 0.1}, {"height_m", 0.1}, {"depth_m", 0.05}});

  const auto before = builtin_identify(m, every_chunk(store), true);
  EXPECT_EQ(before.material.find("irconia"), std::string::npos) << steps(before);

  const std::string doc =
      "# Zirconia\n\nZirconia (ZrO2), a ceramic, has a relative permittivity of about 25 at 60 GHz and a low loss "
      "tangent of about 0.001.\n";
  auto added = store.add_document(bytes(doc), "zirconia.md", *emb);
  ASSERT_TRUE(added) << added.error().message;
  const auto after = builtin_identify(m, every_chunk(store), true);
  EXPECT_EQ(after.material, "zirconia") << steps(after);
  EXPECT_EQ(after.category, "ceramic");
  bool cited = false;
  for (const auto& c : after.citations) cited |= c.document == "zirconia.md";
  EXPECT_TRUE(cited);
}
