// Stages 5 to 7 of the built-in reasoner (reasoner_internal.hpp): the posterior over bulk
// candidates, containers and "undocumented"; the answer (the single best-supported material, or
// unknown), its confidence and candidate list and the steps that state them; the citations.
#include "reasoner_internal.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <string_view>
#include <utility>

#include "llmaterial/physics/reflection.hpp"

namespace llmaterial::rag::detail {

namespace {

// No documented material fits, or "undocumented" is the most probable explanation.
void answer_unknown(const measurement& m, const measured_gamma& mg, const std::vector<candidate_model>& cands,
                    const posterior& post, bool no_fit, const scored* top_of_best_cat, identification& id,
                    reasoning_log& log) {
  const auto& table = post.table;
  const double best_z = post.best_z;
  id.material = "unknown";
  id.category = "unknown";
  id.confidence = 0.0;
  std::string nearest;
  for (const auto& c : cands)
    if (c.has_bulk && (nearest.empty() || c.z < best_z + 1e-9)) nearest = c.name;
  const std::string eps_words =
      mg.valid && !m.conductor_like ? "; the measurement is a dielectric with \xCE\xB5_app \xE2\x89\x88 " +
                                          fmt_eps(physics::lossless_permittivity(mg.g, 0)) +
                                          " that the retrieved documents do not describe"
                                    : "";
  if (no_fit || table.empty())
    log.step("No documented material comes within " + fmt(z_unknown, 1) + " \xCF\x83 of the measurement" +
             (nearest.empty() ? "" : " (nearest: " + nearest + ", " + fmt(best_z, 1) + " \xCF\x83)") + eps_words + ".");
  else
    log.step("The documented candidates fit only weakly or only as broad ranges: a material the retrieved documents do "
             "not describe is the most probable explanation (" + fmt(top_of_best_cat->score, 2) + ")" + eps_words + ".");
  log.step("Answer: unknown (category unknown).");
}

// Posterior of the chosen category × how well the best hypothesis fits × quality factors.
double answer_confidence(const scored& best, double p_cat, const std::vector<candidate_model>& cands,
                         const std::vector<container_model>& conts, double total, const quality& q) {
  double best_entry_z = 1e9;
  bool best_uncertain = false;
  if (best.cand >= 0) {
    best_entry_z = cands[static_cast<std::size_t>(best.cand)].z;
    best_uncertain = cands[static_cast<std::size_t>(best.cand)].uncertain;
  }
  double cont_mass = 0;
  for (auto k : best.conts) best_entry_z = std::min(best_entry_z, conts[k].z);
  for (const auto& cm : conts) cont_mass += total > 0 ? cm.posterior / total : 0;
  const double fit = best_entry_z <= 1.0 ? 1.0 : std::exp(-0.5 * (best_entry_z - 1.0) * (best_entry_z - 1.0));
  double conf = p_cat * fit * q.factor;
  if (best_uncertain) conf *= 0.9;
  if (cont_mass > 0.5) conf *= 0.85;  // thin walls: the permittivity is not conclusive
  return std::clamp(conf, 0.0, 0.95);
}

// How the categories compare, and whether the runner-up is close.
void category_step(const posterior& post, const scored* best, const scored* runner, reasoning_log& log) {
  const auto& by_category = post.by_category;
  std::vector<std::pair<double, std::string>> cats;
  for (const auto& [c, p] : by_category) cats.emplace_back(p, c);
  std::sort(cats.rbegin(), cats.rend());
  std::string cat_line;
  for (std::size_t i = 0; i < cats.size() && i < 4; ++i) {
    if (cats[i].first < 0.005) break;
    cat_line += (cat_line.empty() ? "" : ", ") + (cats[i].second == "unknown" ? std::string("other or undocumented") : cats[i].second) +
                " " + fmt(cats[i].first, 2);
  }
  std::string s = "Posterior by category: " + cat_line + ".";
  if (runner && runner->score > 0.25 * best->score) {
    s += " " + best->name + " (" + best->category + ") and " + runner->name + " (" + runner->category +
         ") both fit; the measurement does not separate them well";
    if ((best->category == "glass" && runner->category == "ceramic") ||
        (best->category == "ceramic" && runner->category == "glass"))
      s += " (glass and ceramic overlap at 60 GHz)";
    s += ".";
  }
  log.step(s);
}

// The decisive evidence for the answer: its bulk match, or the container whose wall explains it.
std::string decisive_evidence(const scored* best, const evidence& ev, const std::vector<container_model>& conts,
                              double total, citation_order& cited) {
  const auto& facts = ev.facts;
  const auto& cands = ev.cands;
  std::string why;
  if (best->cand >= 0 && cands[static_cast<std::size_t>(best->cand)].has_bulk &&
      cands[static_cast<std::size_t>(best->cand)].posterior_bulk / std::max(total, 1e-300) >=
          0.5 * best->score) {
    why = "bulk match " + cited.cite(facts[cands[static_cast<std::size_t>(best->cand)].best_fact].hit);
  } else if (!best->conts.empty()) {
    const auto& cm = conts[best->conts.front()];
    const bool vowel = !cm.name.empty() && std::string_view("aeiouAEIOU").find(cm.name.front()) != std::string_view::npos;
    why = std::string(vowel ? "an " : "a ") + cm.name + (cm.conductor ? " is the documented metal container of that size " : " wall can produce the reading ") +
          cited.cite(facts[cm.fact].hit);
  }
  return why;
}

// The best-supported material and its category, confidence and candidate list.
void answer_material(const reading& r, const evidence& ev, const std::vector<container_model>& conts,
                     const posterior& post, citation_order& cited, identification& id, reasoning_log& log) {
  const auto& table = post.table;
  const std::string& best_cat = post.best_cat;
  const std::string& undocumented_name = post.undocumented_name;
  // best entry in the best category
  const scored* best = nullptr;
  const scored* runner = nullptr;
  for (const auto& e : table) {
    if (e.category == best_cat && !best) best = &e;
    else if (!runner && e.category != best_cat && e.score > 0 && e.name != undocumented_name) runner = &e;
  }
  if (!best) best = &table.front();
  // Metals all reflect alike: several equally good metals → the generic answer.
  std::string material = best->name;
  if (best_cat == "metal") {
    std::vector<std::string> metals;
    for (const auto& e : table)
      if (e.category == "metal" && e.score >= 0.5 * best->score) metals.push_back(e.name);
    if (metals.size() > 1) {
      material = "metal";
      log.step("All documented metals fit equally (" + join(metals, ", ") +
               "): every metal reflects more than 99 %, so the radar cannot tell which one.");
    }
  }
  id.material = material;
  id.category = best_cat;

  // Confidence
  const double p_cat = std::clamp(post.best_cat_p, 0.0, 1.0);
  id.confidence = answer_confidence(*best, p_cat, ev.cands, conts, post.total, r.q);

  // Candidates: best first, up to six entries with a non-negligible score.
  for (const auto& e : table) {
    if (id.candidates.size() >= 6) break;
    if (e.score < 1e-4 && !id.candidates.empty()) break;
    id.candidates.push_back({e.name, e.category, e.score});
  }
  if (material == "metal" && (id.candidates.empty() || id.candidates.front().material != "metal"))
    id.candidates.insert(id.candidates.begin(), candidate{"metal", "metal", p_cat});

  category_step(post, best, runner, log);
  const std::string why = decisive_evidence(best, ev, conts, post.total, cited);
  log.step("Answer: " + material + " (category " + best_cat + "), confidence " + fmt(id.confidence, 2) +
           (why.empty() ? "" : "; " + why) + ".");
}

}  // namespace

posterior compute_posterior(std::vector<candidate_model>& cands, std::vector<container_model>& conts,
                            const hint_cm& hint) {
  posterior post;
  // A hint that says "hollow" leaves the solid-body hypotheses a small share (the wall may be
  // thick enough to act as a half-space); "solid" removes the containers above.
  const double bulk_weight = (hint.hollow.value_or(false) && !conts.empty()) ? 0.1 : 1.0;
  double total = 0;
  for (auto& c : cands) {
    c.posterior_bulk = c.has_bulk ? bulk_weight * c.likelihood : 0.0;
    total += c.posterior_bulk;
  }
  for (auto& cm : conts) {
    cm.posterior = container_row_prior * cm.likelihood;
    total += cm.posterior;
  }
  // Open world: a material no retrieved chunk describes, with the prior of a few documented ones
  // and a flat likelihood over Γ_f ∈ [0, 1]. It keeps a lone or weak match from looking certain.
  const double undocumented = undocumented_prior * 1.0;
  total += undocumented;
  double best_z = 1e9;
  for (const auto& c : cands)
    if (c.has_bulk) best_z = std::min(best_z, c.z);
  for (const auto& cm : conts) best_z = std::min(best_z, cm.z);

  // Per material: bulk + its containers. Containers whose wall is not a documented candidate are
  // their own entries (named by the wall material).
  auto& table = post.table;
  std::map<std::string, std::size_t> table_index;
  auto entry = [&](const std::string& key, const std::string& name, const std::string& cat) -> scored& {
    auto [it, ins] = table_index.emplace(key, table.size());
    if (ins) table.push_back({name, cat, 0.0, -1, {}});
    return table[it->second];
  };
  for (std::size_t k = 0; k < cands.size(); ++k) {
    auto& e = entry(cands[k].key, cands[k].name, cands[k].category);
    e.cand = static_cast<int>(k);
    e.score += total > 0 ? cands[k].posterior_bulk / total : 0.0;
  }
  for (std::size_t k = 0; k < conts.size(); ++k) {
    const auto& cm = conts[k];
    const std::string key = cm.wall_candidate >= 0 ? cands[static_cast<std::size_t>(cm.wall_candidate)].key
                                                   : detail::material_key(cm.wall_name);
    const std::string cat =
        cm.wall_candidate >= 0 ? cands[static_cast<std::size_t>(cm.wall_candidate)].category : cm.category;
    auto& e = entry(key, cm.wall_candidate >= 0 ? cands[static_cast<std::size_t>(cm.wall_candidate)].name : cm.wall_name,
                    cat == "unknown" ? cm.category : cat);
    e.score += total > 0 ? cm.posterior / total : 0.0;
    e.conts.push_back(k);
  }
  table.push_back({"undocumented material", "unknown", total > 0 ? undocumented / total : 1.0, -1, {}});
  const std::string undocumented_name = table.back().name;
  std::stable_sort(table.begin(), table.end(), [](const scored& a, const scored& b) { return a.score > b.score; });

  auto& by_category = post.by_category;
  for (const auto& e : table) by_category[e.category] += e.score;
  // The answer is the single best-supported material (and its category); the category masses are
  // reported beside it and set the confidence. Summing first would favour whichever category a
  // knowledge base happens to list most variants of.
  post.best_cat = table.front().category;
  post.best_cat_p = by_category[post.best_cat];
  post.total = total;
  post.best_z = best_z;
  post.undocumented_name = undocumented_name;
  return post;
}

void decide(const measurement& m, const reading& r, const evidence& ev, const std::vector<container_model>& conts,
            const posterior& post, citation_order& cited, identification& id, reasoning_log& log) {
  const auto& table = post.table;
  const bool no_fit = post.best_z > z_unknown;
  const scored* top_of_best_cat = nullptr;
  for (const auto& e : table)
    if (e.category == post.best_cat) {
      top_of_best_cat = &e;
      break;
    }
  const bool undocumented_wins = top_of_best_cat && top_of_best_cat->name == post.undocumented_name;
  if (no_fit || table.empty() || undocumented_wins)
    answer_unknown(m, r.mg, ev.cands, post, no_fit, top_of_best_cat, id, log);
  else
    answer_material(r, ev, conts, post, cited, id, log);
}

void write_citations(const evidence& ev, const std::vector<container_model>& conts, const citation_order& cited,
                     identification& id) {
  const auto& facts = ev.facts;
  const auto hits = cited.hits;
  for (auto h : cited.used) {
    const auto& ch = hits[h].chunk;
    citation c;
    c.document = ch.document;
    c.chunk_id = ch.id;
    long long evidence_at = -1;  // where in the chunk the first fact used is stated

    // The passage: the heading path and the rows/sentences used from this chunk.
    std::vector<std::string> used;
    for (std::size_t fi = 0; fi < facts.size() && used.size() < 4; ++fi) {
      const auto& f = facts[fi];
      if (f.hit != h || std::find(used.begin(), used.end(), f.evidence) != used.end()) continue;
      bool relevant = std::any_of(conts.begin(), conts.end(), [&](const container_model& cm) { return cm.fact == fi; });
      for (const auto& e : id.candidates)
        if (!f.is_container() && detail::material_key(e.material) == f.key) relevant = true;
      if (relevant) {
        used.push_back(f.evidence);
        if (evidence_at < 0) evidence_at = static_cast<long long>(f.offset);
      }
    }
    // The page of the sentence quoted: that of the first fact used, else of the matched passage.
    if (ch.paged) c.page = evidence_at >= 0 ? page_at(ch.page_start, ch.page_marks, std::size_t(evidence_at)) : hits[h].passage.page;
    std::string text;
    if (used.empty()) {
      text = shorten_utf8(ch.text, 600);  // the chunk already starts with its heading path
    } else {
      text = (ch.heading_path.empty() ? "" : ch.heading_path + ": ") + join(used, " / ");
    }
    c.text = std::move(text);
    id.citations.push_back(std::move(c));
  }
}

}  // namespace llmaterial::rag::detail
