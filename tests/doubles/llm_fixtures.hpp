#pragma once
/// Shared inputs for the LLM tests: a glass-like measurement, three retrieval hits and answers.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "llmaterial/rag/measurement.hpp"
#include "llmaterial/rag/store.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::test {

inline rag::measurement glass_measurement() {
  rag::measurement m;
  m.range_m = rag::measured_value{0.82, 0.81, 0.83};
  m.velocity_mps = rag::measured_value{0.0, -0.01, 0.01};
  m.angle_deg = rag::measured_value{1.5, 0.9, 2.1};
  m.snr_db = rag::measured_value{38.2, 37.5, 38.9};
  m.rcs_m2 = rag::measured_value{0.0031, 0.0027, 0.0035};
  m.reflection_coefficient = rag::measured_value{0.21, 0.18, 0.24};
  m.fresnel_coefficient = rag::measured_value{0.42, 0.39, 0.45};
  m.relative_permittivity = rag::measured_value{6.1, 5.4, 6.9};
  m.normalization = "geometry";
  m.calibrated = true;
  m.incidence_deg = 0;
  m.geometry = rag::geometry_hint_from_json({{"shape", "cylinder"}, {"radius_m", 0.035}, {"height_m", 0.2}});
  m.notes = {"background subtracted"};
  return m;
}

inline rag::hit make_hit(long long id, const std::string& doc, int page, const std::string& text, double score) {
  rag::hit h;
  h.chunk.id = id;
  h.chunk.document = doc;
  h.chunk.page_start = h.chunk.page_end = page;
  h.chunk.text = text;
  h.chunk.paged = doc.size() > 4 && doc.compare(doc.size() - 4, 4, ".pdf") == 0;  // as the store says for PDFs
  h.passage.page = page;
  h.passage.text = text;
  h.score = score;
  return h;
}

inline std::vector<rag::hit> glass_hits() {
  return {make_hit(12, "materials.md", 1, "Soda-lime glass: relative permittivity 6.0-7.5 at 60 GHz, loss tangent 0.02.", 0.05),
          make_hit(15, "plastics.pdf", 3, "PTFE has ε_r 2.05-2.1; polyethylene 2.3; ABS 2.6-2.9.", 0.03),
          make_hit(20, "materials.md", 1, "Metals are conductor-like: Γ_f near 1, ε_r undefined.", 0.02)};
}

inline nlohmann::json glass_answer() {
  return {{"material", "soda-lime glass"},
          {"category", "glass"},
          {"confidence", 0.8},
          {"candidates",
           {{{"material", "soda-lime glass"}, {"category", "glass"}, {"score", 0.8}},
            {{"material", "ABS"}, {"category", "plastic"}, {"score", 0.1}}}},
          {"reasoning", {"1. ε_r 6.1 (5.4-6.9) overlaps glass 6.0-7.5 [chunk 12].", "2. Plastics are far lower [chunk 15]."}},
          {"cited_chunk_ids", {12, 15}}};
}

/// An endpoint with test-sized timeouts.
inline llm::llm_endpoint endpoint(const std::string& kind, const std::string& base_url, const std::string& model) {
  llm::llm_endpoint e;
  e.kind = kind;
  e.base_url = base_url;
  e.model = model;
  e.connect_timeout_s = 2;
  e.first_token_timeout_s = 5;
  e.idle_timeout_s = 5;
  e.total_timeout_s = 10;
  return e;
}

}  // namespace llmaterial::test
