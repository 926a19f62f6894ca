#pragma once
// The built-in reasoner's stages (private to llmaterial_rag; reasoner.hpp builtin_identify is the
// interface, reasoner.cpp says how it decides and runs the stages in order):
//   reasoner.cpp             the measurement in Γ_f space, quality, the physics-only answer, the order
//   reasoner_candidates.cpp  facts → bulk candidates, their likelihoods and reasoning steps
//   reasoner_containers.cpp  thin-wall container hypotheses and their step
//   reasoner_decision.cpp    posterior, answer, confidence, candidate list, citations
//   reasoner_text.cpp        number, name and geometry formatting
#include <algorithm>
#include <cstddef>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "fact_extraction.hpp"
#include "fact_index.hpp"
#include "llmaterial/rag/reasoner.hpp"

namespace llmaterial::rag::detail {

inline constexpr double z_unknown = 2.5;          // no hypothesis within this many σ → unknown
inline constexpr double conductor_gamma_lo = 0.97;
// Prior weights, in units of "one documented material as a solid body".
inline constexpr double undocumented_prior = 3.0;  // none of the documented materials
// Each documented container type whose size matches a cylinder hint. A cup- or bottle-sized
// cylinder is taken to be as likely hollow as solid; a knowledge base describes some 60 materials
// that could make a solid body and some 10 container types of a given size, hence 6 per container
// type. A fixed weight, so that the balance does not depend on how many chunks retrieval returned.
inline constexpr double container_row_prior = 6.0;

// ---- formatting (reasoner_text.cpp) ----------------------------------------------------------

std::string fmt(double v, int decimals);
/// Permittivities: 2 decimals below 10, 1 above, 0 above 100.
std::string fmt_eps(double v);
/// "5.00–7.00", or one number when the range is a point; decimals < 0: fmt_eps.
std::string fmt_range(const value_range& r, int decimals = -1);
std::string fmt_sci(double v);
/// "Porcelain" at a sentence start → "porcelain"; "PTFE", "ABS", "Zirconia (ZrO2)" keep acronyms.
std::string display_name(const std::string& s);
/// At most n bytes, cut at a UTF-8 boundary.
std::string shorten_utf8(const std::string& s, std::size_t n);
std::string join(const std::vector<std::string>& v, const std::string& sep);

// ---- the measurement in Γ_f space ------------------------------------------------------------

struct measured_gamma {
  bool valid = false;
  double g = 0;
  double s_lo = 0.02, s_hi = 0.02;  // one-sided 1σ widths
  bool from_permittivity = false;
};

// The measurement as a split normal (fact_index.hpp, shared with the store's fact index).
inline split_normal dist(const measured_gamma& m) { return {m.g, m.s_lo, m.s_hi}; }
inline double meas_pdf(const measured_gamma& m, double x) { return dist(m).pdf(x); }
inline double interval_likelihood(const measured_gamma& m, double a, double b) { return dist(m).interval_likelihood(a, b); }
inline double interval_z(const measured_gamma& m, double a, double b) { return dist(m).interval_z(a, b); }

// ---- hypotheses ------------------------------------------------------------------------------

struct candidate_model {
  std::string key;
  std::string name;
  std::string category;
  std::vector<std::size_t> facts;  // bulk facts (indices)
  // best bulk fact
  double likelihood = 0;
  double z = 1e9;
  std::size_t best_fact = 0;
  gamma_interval best_gamma;
  bool has_bulk = false;
  bool conductor = false;
  bool uncertain = false;
  bool name_from_table = false;
  // posterior (bulk + containers of this material)
  double posterior = 0;
  double posterior_bulk = 0;
};

struct container_model {
  std::size_t fact = 0;          // the container row
  std::string name;              // "porcelain cup"
  std::string category;
  std::string wall_name;         // "porcelain"
  int wall_candidate = -1;       // index into candidates, or -1 (category-level permittivity)
  value_range eps{0, 0};
  value_range wall_mm{0, 0};     // thickness range used
  double tan_delta = 0.01;
  bool conductor = false;
  double gamma_min = 1, gamma_max = 0;
  double likelihood = 0;
  double z = 1e9;
  double posterior = 0;
};

// The hint in the units the documents use (cm, mm).
struct hint_cm {
  std::string shape;
  double diameter_cm = 0, height_cm = 0;
  bool cylinder = false;        // a cylinder with both dimensions
  std::optional<bool> hollow;   // see rag::geometry_hint
  std::optional<double> wall_mm;
  const geometry_hint* g = nullptr;
};

/// "a cylinder 8.0 cm across and 10.0 cm tall", "no geometry hint".
std::string describe_geometry(const hint_cm& h);

struct quality {
  double factor = 1.0;
  std::vector<std::string> notes;
};

/// Stage 1: the measurement as the hypotheses are compared with it.
struct reading {
  hint_cm hint;
  double psi = 0;     // incidence for the Fresnel comparison, rad
  measured_gamma mg;  // Γ_f with its one-sided 1σ widths
  quality q;          // confidence factor and what lowered it
};

/// The numbered reasoning steps of an identification.
struct reasoning_log {
  identification& id;
  int count = 0;  // steps written so far
  void step(const std::string& s) { id.reasoning.push_back(std::to_string(++count) + ". " + s); }
};

/// The chunks the steps cite, in order of first use; cite() returns the "[chunk N]" mark.
struct citation_order {
  std::span<const hit> hits;
  std::vector<std::size_t> used;  // hit indices
  std::string cite(std::size_t h) {
    if (std::find(used.begin(), used.end(), h) == used.end()) used.push_back(h);
    return "[chunk " + std::to_string(hits[h].chunk.id) + "]";
  }
};

// ---- stage 2 and 3: facts, bulk candidates (reasoner_candidates.cpp) --------------------------

/// The retrieved chunks' facts: bulk candidates (one per material key) and container rows.
struct evidence {
  std::vector<material_fact> facts;         // all facts, in hit order
  std::vector<candidate_model> cands;       // materials with a dielectric value or conductor fact
  std::vector<std::size_t> container_rows;  // facts that are container rows
  std::set<std::size_t> hits_with_facts;    // hits a candidate or container row came from
};

/// Whether any fact can serve as a hypothesis (a value or a conductor statement, not a wall example).
bool any_usable_fact(const std::vector<material_fact>& facts);
/// Groups the facts into candidates (name, category) and container rows.
evidence collect_candidates(std::vector<material_fact> facts);
/// "Read N facts (M materials, K container types) from ... retrieved chunks [ids]."
void facts_step(const evidence& ev, std::span<const hit> hits, reasoning_log& log);
/// A conductor among the candidates, or a conductor container of the hint's size.
bool documents_conductor(const evidence& ev, const hint_cm& hint);
/// Each candidate's best bulk fact: likelihood and z of its Γ interval at incidence psi.
void score_bulk(evidence& ev, const measured_gamma& mgx, double psi);

// ---- stage 4: containers (reasoner_containers.cpp) -------------------------------------------

/// Whether a documented size range (±15 %) admits v; a row that states no size admits any.
bool size_matches(const std::optional<value_range>& r, double v);
/// The thin-wall hypotheses: documented containers of the hint's size, their walls' Γ range.
std::vector<container_model> container_hypotheses(const evidence& ev, const hint_cm& hint, const measured_gamma& mgx);

// ---- stage 5: posterior and decision (reasoner_decision.cpp) ---------------------------------

/// One entry of the posterior table: a material (bulk + its containers) or "undocumented".
struct scored {
  std::string name, category;
  double score = 0;
  int cand = -1;
  std::vector<std::size_t> conts;
};

struct posterior {
  std::vector<scored> table;                  // best first, "undocumented material" among them
  std::map<std::string, double> by_category;  // summed scores
  std::string best_cat;                       // category of the best entry
  double best_cat_p = 0;
  double total = 0;   // normaliser of the scores
  double best_z = 1e9;  // best fit of any hypothesis, σ
  std::string undocumented_name;
};

/// Priors × likelihoods, normalised; sets candidate_model::posterior_bulk and container_model::posterior.
posterior compute_posterior(std::vector<candidate_model>& cands, std::vector<container_model>& conts,
                            const hint_cm& hint);

// ---- stage 6: reasoning steps ----------------------------------------------------------------

/// The best bulk matches (reasoner_candidates.cpp).
void bulk_steps(const evidence& ev, const std::vector<container_model>& conts, const measured_gamma& mgx,
                citation_order& cited, reasoning_log& log);
/// What the geometry says about thin walls (reasoner_containers.cpp).
void thin_wall_step(const evidence& ev, const std::vector<container_model>& conts, const hint_cm& hint,
                    bool conductor_like, citation_order& cited, reasoning_log& log);
/// The answer, its confidence and candidates, and the steps that state them (reasoner_decision.cpp).
void decide(const measurement& m, const reading& r, const evidence& ev, const std::vector<container_model>& conts,
            const posterior& post, citation_order& cited, identification& id, reasoning_log& log);

// ---- stage 7: citations (reasoner_decision.cpp) ----------------------------------------------

/// One citation per cited chunk: the heading path and the rows or sentences used from it.
void write_citations(const evidence& ev, const std::vector<container_model>& conts, const citation_order& cited,
                     identification& id);

}  // namespace llmaterial::rag::detail
