// The built-in reasoner (reasoner.hpp builtin_identify) on crafted chunks: table and sentence
// facts, conductors, `unknown`, open set, thin walls, flags, no-RAG physics, determinism, speed.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "../../../rag/src/fact_extraction.hpp"
#include "llmaterial/rag/document.hpp"
#include "llmaterial/rag/identification.hpp"
#include "llmaterial/rag/reasoner.hpp"

using namespace llmaterial::rag;

namespace {

hit make_hit(long long id, std::string text, std::string document = "crafted.md", std::string heading = "") {
  hit h;
  h.chunk.id = id;
  h.chunk.document_id = 1;
  h.chunk.document = std::move(document);
  h.chunk.heading_path = heading;
  h.chunk.text = heading.empty() ? std::move(text) : heading + "\n\n" + text;
  h.score = 1.0 / (60 + id);
  return h;
}

// ε_r interval → the Fresnel coefficient the DSP would report with it (normal incidence, eq. 16).
double gamma_of(double eps) { return (std::sqrt(eps) - 1) / (std::sqrt(eps) + 1); }

measurement dielectric(double eps, double lo, double hi) {
  measurement m;
  m.relative_permittivity = measured_value{eps, lo, hi};
  m.fresnel_coefficient = measured_value{gamma_of(eps), gamma_of(lo), gamma_of(hi)};
  m.normalization = "geometry";
  m.calibrated = true;
  m.snr_db = measured_value{60, 59.9, 60.1};
  return m;
}

measurement conductor() {
  measurement m;
  m.fresnel_coefficient = measured_value{0.99, 0.93, 1.0};
  m.conductor_like = true;
  m.normalization = "geometry";
  m.calibrated = true;
  m.geometry = geometry_hint_from_json({{"shape", "box"}, {"width_m", 0.12}, {"height_m", 0.08}, {"depth_m", 0.06}});
  return m;
}

const char* crafted_table =
    "| material | category | relative permittivity | loss | apparent eps_r |\n"
    "|---|---|---|---|---|\n"
    "| porcelain | ceramic | 5-7 | tan δ 0.01 | |\n"
    "| soda-lime glass | glass | 6.3–7.0 | tan δ 0.02 | |\n"
    "| PET | plastic | 3.0 | tan δ 0.01 | |\n"
    "| PTFE | plastic | 2.05 | tan δ 5e-4 | |\n"
    "| water | liquid | 10.9 | ε″ 19.7 | 30 |\n";

bool steps_numbered(const identification& id) {
  for (std::size_t i = 0; i < id.reasoning.size(); ++i)
    if (id.reasoning[i].rfind(std::to_string(i + 1) + ". ", 0) != 0) return false;
  return !id.reasoning.empty();
}

std::string all_steps(const identification& id) {
  std::string s;
  for (const auto& r : id.reasoning) s += r + "\n";
  return s;
}

bool cites(const identification& id, long long chunk) {
  for (const auto& c : id.citations)
    if (c.chunk_id == chunk) return true;
  return false;
}

}  // namespace

TEST(BuiltinReasoner, TableFactsIdentifyPtfe) {
  const std::vector<hit> hits{make_hit(12, crafted_table, "plastics.md", "Permittivity at 60 GHz")};
  const auto id = builtin_identify(dielectric(2.05, 1.95, 2.15), hits, true);
  EXPECT_EQ(id.material, "PTFE");
  EXPECT_EQ(id.category, "plastic");
  EXPECT_GT(id.confidence, 0.3);
  EXPECT_EQ(id.backend, "builtin");
  EXPECT_TRUE(id.rag);
  ASSERT_FALSE(id.candidates.empty());
  EXPECT_EQ(id.candidates.front().material, "PTFE");
  EXPECT_TRUE(steps_numbered(id)) << all_steps(id);
  EXPECT_NE(all_steps(id).find("[chunk 12]"), std::string::npos) << all_steps(id);
  ASSERT_TRUE(cites(id, 12));
  EXPECT_EQ(id.citations.front().document, "plastics.md");
  EXPECT_NE(id.citations.front().text.find("PTFE"), std::string::npos);
  EXPECT_FALSE(id.citations.front().page) << "Markdown has no pages";
}

TEST(BuiltinReasoner, CitesThePageTheFactIsStatedOn) {
  // A PDF chunk over pages 3–4: the table (with PTFE) starts on page 4.
  hit h = make_hit(12, std::string("Plastics are common household materials.\n\n") + crafted_table, "plastics.pdf",
                   "Permittivity at 60 GHz");
  h.chunk.paged = true;
  h.chunk.page_start = 3;
  h.chunk.page_end = 4;
  h.chunk.page_marks = {{std::uint32_t(h.chunk.text.find("| material")), 4}};
  h.passage.page = 3;  // the matched passage (the query's words) is on page 3
  const auto id = builtin_identify(dielectric(2.05, 1.95, 2.15), std::vector<hit>{h}, true);
  ASSERT_EQ(id.material, "PTFE");
  ASSERT_TRUE(cites(id, 12));
  ASSERT_TRUE(id.citations.front().page);
  EXPECT_EQ(*id.citations.front().page, 4);
}

TEST(BuiltinReasoner, SentenceFactsFromTextNeverSeen) {
  // Sentences, no table; names the reasoner has never seen.
  const std::vector<hit> hits{
      make_hit(3, "Bakelite has a relative permittivity of about 4.4 to 4.8 at 60 GHz. It is a plastic."),
      make_hit(4, "The dielectric constant of steatite is 5.9."),
      make_hit(5, "Paraffin wax (eps_r ≈ 2.2) is a soft, low-loss solid.")};
  auto a = builtin_identify(dielectric(4.6, 4.4, 4.8), hits, true);
  EXPECT_EQ(a.material, "bakelite") << all_steps(a);
  EXPECT_TRUE(cites(a, 3));
  auto b = builtin_identify(dielectric(5.9, 5.6, 6.2), hits, true);
  EXPECT_EQ(b.material, "steatite") << all_steps(b);
  EXPECT_EQ(b.category, "unknown") << "no chunk states steatite's category";
  auto c = builtin_identify(dielectric(2.2, 2.1, 2.3), hits, true);
  EXPECT_EQ(c.material, "paraffin wax") << all_steps(c);
}

TEST(BuiltinReasoner, ConductorIsTheDocumentedMetal) {
  const std::vector<hit> hits{make_hit(7, "Aluminium is a conductor: at 60 GHz it reflects like a perfect conductor."),
                              make_hit(8, crafted_table)};
  const auto id = builtin_identify(conductor(), hits, true);
  EXPECT_EQ(id.material, "aluminium");
  EXPECT_EQ(id.category, "metal");
  EXPECT_GT(id.confidence, 0.5);
  EXPECT_TRUE(cites(id, 7));
  EXPECT_NE(all_steps(id).find("conductor"), std::string::npos);
}

TEST(BuiltinReasoner, SeveralMetalsGiveTheGenericAnswer) {
  const std::vector<hit> hits{make_hit(7, "Aluminium is a good conductor. Copper, brass and steel are metals.")};
  const auto id = builtin_identify(conductor(), hits, true);
  EXPECT_EQ(id.material, "metal") << "the radar cannot tell one metal from another";
  EXPECT_EQ(id.category, "metal");
  EXPECT_NE(all_steps(id).find("cannot tell"), std::string::npos) << all_steps(id);
}

// Decision documented in reasoner.cpp: conductor-like with no conductor in the documents is still
// a metal (physics says so), named generically, with lower confidence and a warning.
TEST(BuiltinReasoner, ConductorWithoutAMetalFactIsMetalFromPhysics) {
  const std::vector<hit> documented{make_hit(7, "Aluminium is a conductor.")};
  const std::vector<hit> dielectrics_only{make_hit(8, crafted_table)};
  const auto with_fact = builtin_identify(conductor(), documented, true);
  const auto id = builtin_identify(conductor(), dielectrics_only, true);
  EXPECT_EQ(id.material, "metal");
  EXPECT_EQ(id.category, "metal");
  EXPECT_LT(id.confidence, with_fact.confidence);
  ASSERT_FALSE(id.warnings.empty());
  EXPECT_NE(id.warnings.front().find("conductor"), std::string::npos);
}

TEST(BuiltinReasoner, NothingNearIsUnknown) {
  const std::vector<hit> hits{make_hit(12, crafted_table)};
  const auto id = builtin_identify(dielectric(40, 38, 42), hits, true);
  EXPECT_EQ(id.material, "unknown");
  EXPECT_EQ(id.category, "unknown");
  EXPECT_EQ(id.confidence, 0.0);
  EXPECT_NE(all_steps(id).find("No documented material"), std::string::npos) << all_steps(id);
}

TEST(BuiltinReasoner, WaterIsMatchedByItsApparentPermittivity) {
  // Only ε′ and ε″ are given: the reasoner must see that water reflects like ε_app ≈ 31, not 10.9.
  const std::vector<hit> hits{make_hit(2,
                                       "| material | category | ε′ (60 GHz) | loss |\n|---|---|---|---|\n"
                                       "| water | liquid | 10.9 | ε″ 19.7 |\n| alumina | ceramic | 9.8 | tan δ 1e-4 |\n")};
  const auto wet = builtin_identify(dielectric(30, 26, 35), hits, true);
  EXPECT_EQ(wet.material, "water") << all_steps(wet);
  EXPECT_EQ(wet.category, "liquid");
  const auto dry = builtin_identify(dielectric(10.0, 9.3, 10.7), hits, true);
  EXPECT_EQ(dry.material, "alumina") << "ε_app ≈ 10 is alumina, not water's ε′ of 10.9\n" << all_steps(dry);
}

TEST(BuiltinReasoner, OpenSetMaterialFromANewChunk) {
  const hit zirconia = make_hit(41, "Zirconia (ZrO2), a ceramic, has a relative permittivity of about 25 at 60 GHz.",
                                "zirconia.md");
  const std::vector<hit> base{make_hit(12, std::string(crafted_table).substr(0, std::string(crafted_table).find("| water")))};
  std::vector<hit> with = base;
  with.push_back(zirconia);
  const auto m = dielectric(24, 21, 28);
  const auto before = builtin_identify(m, base, true);
  EXPECT_EQ(before.category, "unknown") << all_steps(before);
  EXPECT_EQ(before.material.find("irconia"), std::string::npos);
  const auto after = builtin_identify(m, with, true);
  EXPECT_EQ(after.material, "zirconia") << all_steps(after);
  EXPECT_EQ(after.category, "ceramic");
  EXPECT_TRUE(cites(after, 41));
  bool doc = false;
  for (const auto& c : after.citations) doc |= c.document == "zirconia.md";
  EXPECT_TRUE(doc);
}

TEST(BuiltinReasoner, GlassAndPorcelainOverlapGivesModerateConfidence) {
  const std::vector<hit> hits{make_hit(12, crafted_table)};
  const auto id = builtin_identify(dielectric(6.5, 6.0, 7.0), hits, true);
  EXPECT_TRUE(id.category == "glass" || id.category == "ceramic") << id.category;
  EXPECT_LT(id.confidence, 0.7);
  const std::string steps = all_steps(id);
  EXPECT_NE(steps.find("porcelain"), std::string::npos);
  EXPECT_NE(steps.find("soda-lime glass"), std::string::npos);
  EXPECT_NE(steps.find("overlap"), std::string::npos) << steps;
}

TEST(BuiltinReasoner, QualityFlagsLowerTheConfidence) {
  const std::vector<hit> hits{make_hit(12, crafted_table)};
  const auto good = builtin_identify(dielectric(2.05, 1.95, 2.15), hits, true);
  auto m = dielectric(2.05, 1.95, 2.15);
  m.low_snr = true;
  m.normalization = "prca";
  const auto poor = builtin_identify(m, hits, true);
  EXPECT_EQ(poor.material, "PTFE");
  EXPECT_LT(poor.confidence, 0.6 * good.confidence);
  EXPECT_NE(all_steps(poor).find("low SNR"), std::string::npos);
  EXPECT_NE(all_steps(poor).find("PRCA"), std::string::npos);
}

TEST(BuiltinReasoner, ThinWallContainerReadingIsExplainedByTheWall) {
  // A cup-sized cylinder reading like skin: the documented containers explain it as a wall at
  // resonance; the answer is a wall material, with a thin-wall caveat.
  const char* containers =
      "| container | category | wall material | wall ε′ | wall loss | diameter (cm) | height (cm) | wall thickness (mm) |\n"
      "|---|---|---|---|---|---|---|---|\n"
      "| porcelain cup | ceramic | porcelain | 5–7 | tan δ 0.01 | 7–9 | 6–10 | 2.5–4 |\n"
      "| PET bottle | plastic | PET | 3.0 | tan δ 0.01 | 5–10 | 15–35 | 0.2–0.4 |\n";
  const std::vector<hit> hits{make_hit(30, containers, "walls.md"),
                              make_hit(31, "The apparent permittivity of human skin (category biological) is about 17 to 20.")};
  auto m = dielectric(17, 14, 22);
  m.geometry = geometry_hint_from_json({{"shape", "cylinder"}, {"radius_m", 0.04}, {"height_m", 0.09}});
  const auto id = builtin_identify(m, hits, true);
  EXPECT_EQ(id.category, "ceramic") << all_steps(id);
  EXPECT_EQ(id.material, "porcelain");
  EXPECT_NE(all_steps(id).find("slab resonance"), std::string::npos);
  EXPECT_TRUE(cites(id, 30));
  // The PET bottle (15–35 cm tall) does not match a 9 cm cylinder.
  EXPECT_EQ(all_steps(id).find("PET walls"), std::string::npos) << all_steps(id);

  // Told that the object is solid, the same reading is skin-like.
  m.geometry = geometry_hint_from_json({{"shape", "cylinder"}, {"radius_m", 0.04}, {"height_m", 0.09}, {"solid", true}});
  const auto solid = builtin_identify(m, hits, true);
  EXPECT_EQ(solid.category, "biological") << all_steps(solid);
}

TEST(BuiltinReasoner, WithoutRagOnlyPhysics) {
  const std::vector<hit> hits{make_hit(12, crafted_table)};
  const auto metal = builtin_identify(conductor(), hits, false);
  EXPECT_EQ(metal.material, "metal");
  EXPECT_EQ(metal.category, "metal");
  EXPECT_FALSE(metal.rag);
  EXPECT_TRUE(metal.citations.empty()) << "without RAG nothing is cited, even when hits are passed";
  EXPECT_GT(metal.confidence, 0.7);

  const auto diel = builtin_identify(dielectric(2.05, 1.95, 2.15), hits, false);
  EXPECT_EQ(diel.material, "unknown dielectric");
  EXPECT_EQ(diel.category, "unknown");
  EXPECT_TRUE(diel.citations.empty());
  EXPECT_NE(all_steps(diel).find("cannot name a dielectric"), std::string::npos) << all_steps(diel);
  EXPECT_TRUE(steps_numbered(diel));
}

TEST(BuiltinReasoner, RagWithNothingRetrievedFallsBackToPhysics) {
  const auto id = builtin_identify(dielectric(2.05, 1.95, 2.15), {}, true);
  EXPECT_EQ(id.category, "unknown");
  EXPECT_TRUE(id.rag);
  ASSERT_FALSE(id.warnings.empty());
  const std::vector<hit> prose{make_hit(1, "The radar measures range, velocity and angle.")};
  const auto p = builtin_identify(conductor(), prose, true);
  EXPECT_EQ(p.category, "metal");
}

TEST(BuiltinReasoner, DeterministicJson) {
  const std::vector<hit> hits{make_hit(12, crafted_table), make_hit(7, "Aluminium is a conductor.")};
  const auto m = dielectric(6.5, 6.0, 7.0);
  EXPECT_EQ(to_json(builtin_identify(m, hits, true)).dump(), to_json(builtin_identify(m, hits, true)).dump());
}

// The < 20 ms goal of builtin_identify after retrieval is measured by bench/rag BM_BuiltinIdentify
// (docs/performance.md), not by a timed unit test.

// ---------------------------------------------------------------------------------------------
// The fact extractor on its own: the sentence and table forms it must read in unseen text.

namespace {

std::vector<detail::material_fact> facts_of(const std::string& text) { return detail::extract_facts(text); }

const detail::material_fact* find_fact(const std::vector<detail::material_fact>& v, const std::string& key) {
  for (const auto& f : v)
    if (f.key == key && (f.eps || f.apparent || f.conductor || f.rho)) return &f;
  return nullptr;
}

}  // namespace

TEST(FactExtraction, SentenceForms) {
  const auto f = facts_of(
      "Porcelain and stoneware have a relative permittivity of about 5 to 7 at 60 GHz. "
      "The permittivity of PMMA is 2.6. Silicone (εr 2.9–3.1) is used for seals. "
      "Teflon has ε′ = 2.1 ± 0.05 at 60 GHz. Zirconia (ZrO₂), a ceramic, has a relative permittivity of about 25. "
      "Yttria is a dense technical ceramic. Its relative permittivity at 60 GHz is about 11. "
      "Water has ε = 10.9 − j19.7 at 60 GHz. Honey has an apparent permittivity of about 12. "
      "Tungsten is a good conductor. Glass is not a conductor.");
  auto range = [&](const char* key, double lo, double hi) {
    const auto* x = find_fact(f, key);
    ASSERT_NE(x, nullptr) << key;
    const auto& r = x->eps ? *x->eps : *x->apparent;
    EXPECT_NEAR(r.lo, lo, 1e-9) << key;
    EXPECT_NEAR(r.hi, hi, 1e-9) << key;
  };
  range("porcelain", 5, 7);
  range("stoneware", 5, 7);
  range("pmma", 2.6, 2.6);
  range("silicone", 2.9, 3.1);
  range("teflon", 2.05, 2.15);
  range("zirconia", 25, 25);
  range("yttria", 11, 11);
  EXPECT_EQ(find_fact(f, "zirconia")->category, "ceramic");
  EXPECT_EQ(find_fact(f, "yttria")->category, "ceramic");
  ASSERT_NE(find_fact(f, "water"), nullptr);
  ASSERT_TRUE(find_fact(f, "water")->eps_imag);
  EXPECT_NEAR(find_fact(f, "water")->eps_imag->lo, 19.7, 1e-9);
  ASSERT_NE(find_fact(f, "honey"), nullptr);
  EXPECT_TRUE(find_fact(f, "honey")->apparent);
  ASSERT_NE(find_fact(f, "tungsten"), nullptr);
  EXPECT_TRUE(find_fact(f, "tungsten")->conductor);
  EXPECT_EQ(find_fact(f, "tungsten")->category, "metal");
  EXPECT_EQ(find_fact(f, "glass"), nullptr) << "a negated statement is not a fact";
}

TEST(FactExtraction, TheSubjectSentenceMayGoOnAfterTheCategory) {
  // "X is a ... ceramic used for / valued for / and ..." names X's category, and the next
  // sentence's "Its (relative | complex | measured) permittivity" refers to X.
  const auto f = facts_of(
      "Yttria-stabilised zirconia is a dense white technical ceramic used for implants. Its complex permittivity at "
      "60 GHz is ε = 25 − j0.05. Aluminium nitride is a ceramic valued for its thermal conductivity. Its relative "
      "permittivity is between 8.4 and 8.9. Barium tetratitanate is a ceramic, widely used in filters. Its measured "
      "permittivity is about 39. Basalt fibre is a glass fibre material. Its relative permittivity is 5.");
  const auto* ysz = find_fact(f, "yttria-stabilised zirconia");
  ASSERT_NE(ysz, nullptr);
  ASSERT_TRUE(ysz->eps);
  EXPECT_NEAR(ysz->eps->lo, 25, 1e-9);
  EXPECT_EQ(ysz->category, "ceramic");
  const auto* aln = find_fact(f, "aluminium nitride");
  ASSERT_NE(aln, nullptr);
  EXPECT_NEAR(aln->eps->lo, 8.4, 1e-9);
  EXPECT_NEAR(aln->eps->hi, 8.9, 1e-9);
  EXPECT_EQ(aln->category, "ceramic");
  ASSERT_NE(find_fact(f, "barium tetratitanate"), nullptr);
  EXPECT_EQ(find_fact(f, "barium tetratitanate")->category, "ceramic");
  // "a glass fibre material": glass qualifies a noun, it is not the category.
  for (const auto& x : f)
    if (x.key.find("basalt") != std::string::npos) {
      EXPECT_NE(x.category, "glass") << x.evidence;
    }
}

TEST(FactExtraction, WhatIsNotAMaterialFact) {
  const auto f = facts_of(
      "The static permittivity of water is about 80. A measured ε_r of 6 is consistent with glass. "
      "The radar has a relative permittivity resolution of 0.1. The Liebe 1991 model gives ε = 10.9 − j19.7. "
      "A 2.5 mm soda-lime glass wall has an apparent permittivity of 20.");
  for (const auto& x : f) {
    EXPECT_NE(x.key, "water") << x.evidence;
    EXPECT_EQ(x.key.find("measured"), std::string::npos) << x.evidence;
    EXPECT_NE(x.key, "radar") << x.evidence;
    if (x.key.find("wall") != std::string::npos) {
      EXPECT_TRUE(x.thin_wall_example) << x.evidence;
    }
  }
}

TEST(FactExtraction, TablesWithoutACategoryColumnAndWithUnits) {
  const auto f = facts_of(
      "# Technical ceramics\n\n"
      "| Material | Dielectric constant | Loss tangent | f (GHz) |\n|---|---|---|---|\n"
      "| Zirconia | 25 | 0.001 | 60 |\n| Steatite | 5.8 (at 10 GHz) | 0.002 | 10 |\n| 2.4 | 3 | 0.1 | 1 |\n");
  ASSERT_NE(find_fact(f, "zirconia"), nullptr);
  EXPECT_EQ(find_fact(f, "zirconia")->category, "ceramic") << "from the heading";
  ASSERT_TRUE(find_fact(f, "zirconia")->tan_delta);
  EXPECT_NEAR(find_fact(f, "zirconia")->tan_delta->lo, 0.001, 1e-12);
  ASSERT_NE(find_fact(f, "steatite"), nullptr);
  EXPECT_NEAR(find_fact(f, "steatite")->eps->lo, 5.8, 1e-9);
  EXPECT_TRUE(find_fact(f, "steatite")->uncertain) << "measured at 10 GHz, not 60";
  EXPECT_EQ(find_fact(f, "2.4"), nullptr) << "a number is not a material name";
}
