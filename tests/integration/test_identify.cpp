// Identification end to end: simulated captures → DSP → retrieval over a real SQLite knowledge
// base (shipped kb_docs + uploads) → built-in reasoner. The paper's ablation (7/7 with RAG) and the
// open-set promise (a material only an uploaded document describes becomes identifiable).
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>

#include "llmaterial/llm/llm.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/identify.hpp"
#include "llmaterial/sim/scene_json.hpp"
#include "pipeline_helpers.hpp"

namespace fs = std::filesystem;
using namespace llmaterial;
using namespace llmaterial::pipeline;
using namespace llmaterial::sim;
using llmaterial::test::file_request;
using llmaterial::test::calibrate_files;
using llmaterial::test::identify_files;
using nlohmann::json;

namespace {

fs::path fresh_dir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("llmaterial-id-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// Simulates `spec` one capture per object, calibrates, and returns requests ready to identify.
std::vector<std::pair<std::string, file_request>> prepare(const scene_spec& spec, const fs::path& dir,
                                                          std::map<std::string, json>* truth = nullptr) {
  auto ds = write_object_dataset(spec, dir);
  EXPECT_TRUE(ds) << ds.error();
  file_request cal_req;
  cal_req.capture = dir / "calibration" / "sphere.bin";
  cal_req.cfg = dir / "radar.cfg";
  cal_req.background = dir / "background.bin";
  auto cal = calibrate_files(cal_req, 0.063);
  EXPECT_TRUE(cal) << cal.error().text();
  EXPECT_TRUE(write_calibration(*cal, dir / "cal.json"));
  std::vector<std::pair<std::string, file_request>> out;
  for (const auto& c : ds->captures) {
    file_request req = cal_req;
    req.capture = dir / c.capture;
    req.calibration = dir / "cal.json";
    req.geometry = *geometry_from_text_or_file((dir / c.geometry).string());
    out.emplace_back(c.name, req);
    if (truth) (*truth)[c.name] = c.truth;
  }
  return out;
}

}  // namespace

TEST(Identify, PaperPresetAblationWithBuiltinReasoner) {
  const auto dir = fresh_dir("paper");
  auto spec = preset_scene("paper");
  ASSERT_TRUE(spec);
  std::map<std::string, json> truth;
  auto reqs = prepare(*spec, dir, &truth);
  ASSERT_EQ(reqs.size(), 7u);
  auto kb = open_knowledge_base(dir / "kb.sqlite", rag::make_builtin_embedder());
  ASSERT_TRUE(kb) << kb.error().text();
  EXPECT_TRUE(kb->warnings.empty()) << kb->warnings.front();

  int with_rag = 0, without_rag = 0;
  for (auto& [name, req] : reqs) {
    SCOPED_TRACE(name);
    const std::string category = truth[name].at("category").get<std::string>();
    identify_options with;
    with.rag = true;
    auto r = identify_files(req, &*kb, with, builtin_reasoner());
    ASSERT_TRUE(r) << r.error().text();
    const json& id = r->json.at("identification");
    for (const char* k : {"material", "category", "confidence", "candidates", "reasoning", "citations", "backend", "rag"})
      EXPECT_TRUE(id.contains(k)) << k;
    EXPECT_EQ(id.at("backend"), "builtin");
    EXPECT_TRUE(id.at("rag").get<bool>());
    EXPECT_FALSE(id.at("reasoning").empty());
    EXPECT_FALSE(id.at("citations").empty()) << "a RAG answer cites its sources";
    for (const auto& c : id.at("citations")) {
      EXPECT_TRUE(c.at("document").is_string());
      EXPECT_GT(c.at("chunk_id").get<long long>(), 0);
      EXPECT_FALSE(c.at("text").get<std::string>().empty());
    }
    if (id.at("category") == category) ++with_rag;
    else if (name == "glass_cup") EXPECT_EQ(id.at("category"), "ceramic") << "glass and ceramic overlap; nothing else is defensible";
    else ADD_FAILURE() << "with RAG: " << id.at("material") << " (" << id.at("category") << "), truth " << category << "\n"
                       << id.at("reasoning").dump(2);

    identify_options without;
    without.rag = false;
    auto plain = identify_files(req, nullptr, without, builtin_reasoner());
    ASSERT_TRUE(plain) << plain.error().text();
    EXPECT_FALSE(plain->json["identification"]["rag"].get<bool>());
    EXPECT_TRUE(plain->json["identification"]["citations"].empty());
    if (plain->json["identification"]["category"] == category) ++without_rag;
  }
  // The paper's Table 2 is 7/7 with the knowledge base and 2/7 without. Without it only physics
  // is known: conductors are metal, a dielectric cannot be named — exactly 2/7 here too. With it
  // the built-in reasoner reaches 6/7. The glass cup (2.5 mm wall, Γ_f 0.65) and the porcelain cup
  // (Γ_f 0.61) overlap within their 68 % intervals: both are thin walls near a reflection maximum,
  // and not even the spectrum across the chirp separates them (docs/physics.md §8: posterior
  // ratio 1.08 with four sub-bands), so glass vs ceramic is decided by priors. The dataset's hints
  // say which objects are hollow (what a camera sees); without that, a 7 × 22 cm cylinder reading
  // ε 2.7 is better explained by solid plastic than by a 3 mm glass wall, and the glass bottle
  // goes too. The assertion is the measured figure, not the paper's.
  EXPECT_GE(with_rag, 6);
  EXPECT_EQ(without_rag, 2);
  std::cout << "[ablation] with RAG " << with_rag << "/7, without RAG " << without_rag << "/7\n";
}

TEST(Identify, ThickPresetWithBuiltinReasoner) {
  // Solid bodies (half-spaces), hints saying so: the measured ε_r is within 11 % (test_pipeline),
  // and the knowledge base names 6 of 8 by category. The two misses are overlaps, not bugs: the
  // glass block reads ε 5.6 (true 6.31), nearest the porcelain of the documents (nominal 6); PMMA
  // (2.61) and chipboard (2.58) are the same to the radar.
  const auto dir = fresh_dir("thick");
  auto spec = preset_scene("thick");
  ASSERT_TRUE(spec);
  std::map<std::string, json> truth;
  auto reqs = prepare(*spec, dir, &truth);
  ASSERT_EQ(reqs.size(), 8u);
  auto kb = open_knowledge_base(dir / "kb.sqlite", rag::make_builtin_embedder());
  ASSERT_TRUE(kb) << kb.error().text();
  int correct = 0;
  std::string misses;
  for (auto& [name, req] : reqs) {
    ASSERT_TRUE(req.geometry && req.geometry->hollow && !*req.geometry->hollow) << name << ": the dataset says it is solid";
    identify_options with;
    with.rag = true;
    auto r = identify_files(req, &*kb, with, builtin_reasoner());
    ASSERT_TRUE(r) << r.error().text();
    const json& id = r->json.at("identification");
    if (id.at("category") == truth[name].at("category")) ++correct;
    else misses += name + " -> " + id.at("material").get<std::string>() + " (" + id.at("category").get<std::string>() + "); ";
  }
  EXPECT_GE(correct, 6) << misses;
  std::cout << "[thick] with RAG " << correct << "/8; misses: " << misses << "\n";
}

TEST(Identify, OpenSetMaterialFromAnUploadedDocument) {
  // A solid block of a material the shipped documents do not describe (ε ≈ 25). A block, not a
  // cylinder: a cup-sized cylinder reading ε 25 is equally explained by a resonant glass wall
  // (kb_docs 06), which is a different ambiguity than the one this test is about.
  const auto dir = fresh_dir("openset");
  const json scene = json::parse(R"({
    "name": "openset", "frames": 8, "seed": 11, "noise_std_counts": 2.0,
    "objects": [{"name": "zirconia_block", "material": {"eps": [25.0, -0.05]}, "category": "ceramic",
                 "shape": {"shape": "box", "width_m": 0.10, "height_m": 0.08, "depth_m": 0.05}, "range_m": 0.9, "angle_deg": 0}]
  })");
  auto spec = scene_from_json(scene);
  ASSERT_TRUE(spec) << spec.error();
  auto reqs = prepare(*spec, dir);
  ASSERT_EQ(reqs.size(), 1u);
  auto& req = reqs[0].second;
  identify_options with;
  with.rag = true;

  // The shipped documents are loaded (as for every user): the upload has to reach the reasoner
  // past ~60 long chunks that share the query's vocabulary — through the fact index, since text
  // retrieval alone ranked it 56th. A user's other upload sits beside it.
  auto kb = open_knowledge_base(dir / "kb.sqlite", rag::make_builtin_embedder());
  ASSERT_TRUE(kb) << kb.error().text();
  const fs::path other = dir / "plastics.md";
  std::ofstream(other) << "# Plastics\n\nPolytetrafluoroethylene (PTFE), a plastic, has a relative permittivity of about 2.05.\n";
  auto other_bytes = read_file_bytes(other);
  ASSERT_TRUE(other_bytes) << other_bytes.error();
  ASSERT_TRUE(add_document(*kb, *other_bytes, other.filename().string()));
  auto before = identify_files(req, &*kb, with, builtin_reasoner());
  ASSERT_TRUE(before) << before.error().text();
  const double eps = before->json["parameters"]["relative_permittivity"].get<double>();
  EXPECT_NEAR(eps, 25.0, 25.0 * 0.15);
  const std::string before_material = before->json["identification"]["material"].get<std::string>();
  EXPECT_EQ(before_material.find("irconia"), std::string::npos) << "nothing in the shipped documents names zirconia";

  const fs::path doc = dir / "zirconia.md";
  std::ofstream(doc) << "# Zirconia ceramics at millimetre waves\n\n"
                        "Yttria-stabilised zirconia (ZrO2) is a dense technical ceramic. Its relative permittivity at 60 GHz "
                        "is about 25 (range 23 to 28), with a low loss tangent of about 0.001, so a thick zirconia part "
                        "reflects strongly for a dielectric.\n";
  auto doc_bytes = read_file_bytes(doc);
  ASSERT_TRUE(doc_bytes) << doc_bytes.error();
  auto added = add_document(*kb, *doc_bytes, doc.filename().string());
  ASSERT_TRUE(added) << added.error().text();
  auto after = identify_files(req, &*kb, with, builtin_reasoner());
  ASSERT_TRUE(after) << after.error().text();
  const json& id = after->json["identification"];
  std::string retrieved;  // for the failure message: what reached the reasoner, and from which list
  for (const auto& h : after->result.hits)
    retrieved += "  chunk " + std::to_string(h.chunk.id) + " " + h.chunk.document + " bm25 #" +
                 std::to_string(h.bm25_rank.value_or(0)) + " vector #" + std::to_string(h.vector_rank.value_or(0)) +
                 " facts #" + std::to_string(h.fact_rank.value_or(0)) + " " + h.fact_material + "\n";
  EXPECT_NE(id["material"].get<std::string>().find("irconia"), std::string::npos) << id.dump(2) << retrieved;
  EXPECT_EQ(id["category"], "ceramic");
  bool cites_upload = false;
  for (const auto& c : id["citations"]) cites_upload |= c["document"] == "zirconia.md";
  EXPECT_TRUE(cites_upload) << id["citations"].dump(2);
  // The JSON shows what was retrieved and through which list: the upload came by the fact index.
  bool upload_by_facts = false;
  for (const auto& r : id["retrieved"])
    if (r["document"] == "zirconia.md") upload_by_facts = r.contains("fact_rank") && r["fact_material"].get<std::string>().find("irconia") != std::string::npos;
  EXPECT_TRUE(upload_by_facts) << id["retrieved"].dump(2);
  EXPECT_EQ(id["retrieved"].size(), 6u);
}

TEST(Identify, UnreachableLlmFallsBackToBuiltin) {
  const auto dir = fresh_dir("fallback");
  auto spec = preset_scene("calibration");
  ASSERT_TRUE(spec);
  auto reqs = prepare(*spec, dir);
  auto& req = reqs.at(0).second;
  identify_options with;
  with.rag = true;
  auto kb = open_knowledge_base(dir / "kb.sqlite", rag::make_builtin_embedder());
  ASSERT_TRUE(kb) << kb.error().text();
  llm::llm_endpoint e;
  e.kind = "ollama";
  e.base_url = "http://127.0.0.1:9";  // discard port: nothing listens
  e.model = "deepseek-r1:14b";
  e.connect_timeout_s = 2;
  llm::llm_settings settings;
  settings.endpoints = {e};
  auto r = identify_files(req, &*kb, with, llm::make_reasoner(settings));
  ASSERT_TRUE(r) << r.error().text();
  const json& id = r->json["identification"];
  EXPECT_EQ(id["backend"], "builtin");
  ASSERT_FALSE(id["warnings"].empty());
  EXPECT_NE(id["warnings"].dump().find("127.0.0.1:9"), std::string::npos) << id["warnings"].dump();
  EXPECT_EQ(id["category"], "metal");  // the calibration sphere is a metal sphere
}
