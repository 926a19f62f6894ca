// Stages 2 and 3 of the built-in reasoner (reasoner_internal.hpp): the retrieved facts grouped
// into bulk candidates, each scored by its best fact's Γ_f interval, and the steps that show the
// best bulk matches.
#include "reasoner_internal.hpp"

#include <algorithm>
#include <map>
#include <numeric>
#include <string>

namespace llmaterial::rag::detail {

namespace {

// Majority category of a candidate's facts (ignoring empty).
std::string majority_category(const std::vector<material_fact>& facts, const std::vector<std::size_t>& idx) {
  std::map<std::string, int> count;
  for (auto i : idx)
    if (!facts[i].category.empty()) count[facts[i].category] += facts[i].from_table ? 2 : 1;
  std::string best;
  int n = 0;
  for (const auto& [c, k] : count)
    if (k > n) {
      best = c;
      n = k;
    }
  return best;
}

// "gives porcelain ε′ 5–7", "lists aluminium as a conductor".
std::string fact_statement(const std::string& name, const material_fact& f) {
  if (f.conductor && !f.eps && !f.apparent) {
    std::string s = "lists " + name + " as a conductor";
    if (f.rho) s += " (\xCF\x81 " + fmt_range(*f.rho, 4) + ")";
    return s;
  }
  std::string s = "gives " + name + " ";
  if (f.apparent) {
    s += "an apparent \xCE\xB5_r of " + fmt_range(*f.apparent);
    if (f.eps) s += " (\xCE\xB5\xE2\x80\xB2 " + fmt_range(*f.eps) + ")";
    return s;
  }
  if (f.eps) {
    s += "\xCE\xB5\xE2\x80\xB2 " + fmt_range(*f.eps);
    if (f.eps_imag) s += ", \xCE\xB5\xE2\x80\xB3 " + fmt_range(*f.eps_imag, -1);
    else if (f.tan_delta)
      s += ", tan \xCE\xB4 " + fmt_sci(f.tan_delta->lo) +
           (f.tan_delta->hi != f.tan_delta->lo ? "\xE2\x80\x93" + fmt_sci(f.tan_delta->hi) : "");
    return s;
  }
  if (f.rho) return s + "a half-space \xCF\x81 of " + fmt_range(*f.rho, 3);
  return s + "category " + f.category;
}

std::string fit_words(double z, const gamma_interval& gi, const measured_gamma& mg) {
  if (z <= 0) return "overlaps the measured interval";
  const std::string side = gi.hi < mg.g ? "below" : "above";
  return fmt(z, 1) + " \xCF\x83 " + side + " the measured value";
}

}  // namespace

bool any_usable_fact(const std::vector<material_fact>& facts) {
  bool any_usable = false;
  for (const auto& f : facts)
    if (!f.thin_wall_example && (f.has_dielectric_value() || f.conductor)) any_usable = true;
  return any_usable;
}

evidence collect_candidates(std::vector<material_fact> all) {
  evidence ev;
  ev.facts = std::move(all);
  const auto& facts = ev.facts;
  auto& cands = ev.cands;
  auto& container_rows = ev.container_rows;
  auto& hits_with_facts = ev.hits_with_facts;
  std::map<std::string, std::size_t> by_key;
  std::map<std::string, std::string> category_of_key;  // category-only statements
  for (std::size_t i = 0; i < facts.size(); ++i) {
    const auto& f = facts[i];
    if (f.thin_wall_example) continue;
    if (f.is_container()) {
      container_rows.push_back(i);
      hits_with_facts.insert(f.hit);
      continue;
    }
    if (!f.has_dielectric_value() && !f.conductor) {
      if (!f.category.empty()) category_of_key.emplace(f.key, f.category);
      continue;
    }
    hits_with_facts.insert(f.hit);
    auto [it, inserted] = by_key.emplace(f.key, cands.size());
    if (inserted) {
      candidate_model c;
      c.key = f.key;
      c.name = display_name(f.material);
      cands.push_back(std::move(c));
    }
    auto& c = cands[it->second];
    if (f.from_table && !c.name_from_table) {  // table rows name materials more carefully
      c.name = display_name(f.material);
      c.name_from_table = true;
    }
    c.facts.push_back(i);
  }
  for (auto& c : cands) {
    c.category = majority_category(facts, c.facts);
    if (c.category.empty()) {
      if (auto it = category_of_key.find(c.key); it != category_of_key.end()) c.category = it->second;
    }
    if (c.category.empty()) c.category = "unknown";
  }
  return ev;
}

void facts_step(const evidence& ev, std::span<const hit> hits, reasoning_log& log) {
  const auto& facts = ev.facts;
  const auto& cands = ev.cands;
  const auto& container_rows = ev.container_rows;
  const auto& hits_with_facts = ev.hits_with_facts;
  std::vector<std::string> ids;
  for (auto h : hits_with_facts) ids.push_back(std::to_string(hits[h].chunk.id));
  const auto plural = [](std::size_t n, const char* one, const char* many) {
    return std::to_string(n) + " " + (n == 1 ? one : many);
  };
  log.step("Read " + plural(facts.size(), "fact", "facts") + " (" + plural(cands.size(), "material", "materials") +
           (container_rows.empty() ? std::string()
                                   : ", " + plural(container_rows.size(), "container type", "container types")) +
           ") from " + std::to_string(hits_with_facts.size()) + " of " + std::to_string(hits.size()) +
           " retrieved chunks [" + join(ids, ", ") + "].");
}

bool documents_conductor(const evidence& ev, const hint_cm& hint) {
  const auto& facts = ev.facts;
  const auto& cands = ev.cands;
  const auto& container_rows = ev.container_rows;
  return std::any_of(cands.begin(), cands.end(),
              [&](const candidate_model& c) {
                return std::any_of(c.facts.begin(), c.facts.end(), [&](std::size_t i) { return facts[i].conductor; });
              }) ||
  (hint.cylinder && std::any_of(container_rows.begin(), container_rows.end(), [&](std::size_t i) {
     return facts[i].conductor && size_matches(facts[i].diameter_cm, hint.diameter_cm) &&
            size_matches(facts[i].height_cm, hint.height_cm);
   }));
}

// What a bulk fact predicts for Γ at incidence psi: fact_index.hpp predicted_gamma (the same
// mapping ranks chunks in the store's fact index).
void score_bulk(evidence& ev, const measured_gamma& mgx, double psi) {
  const auto& facts = ev.facts;
  for (auto& c : ev.cands) {
    for (auto i : c.facts) {
      const auto& f = facts[i];
      auto gi = predicted_gamma(f, psi);
      if (!gi) continue;
      const double L = interval_likelihood(mgx, gi->lo, gi->hi);
      const double z = interval_z(mgx, gi->lo, gi->hi);
      if (!c.has_bulk || L > c.likelihood) {
        c.likelihood = L;
        c.z = z;
        c.best_fact = i;
        c.best_gamma = *gi;
        c.has_bulk = true;
      }
      if (f.conductor) c.conductor = true;
    }
    c.uncertain = c.has_bulk && facts[c.best_fact].uncertain;
  }
}

void bulk_steps(const evidence& ev, const std::vector<container_model>& conts, const measured_gamma& mgx,
                citation_order& cited, reasoning_log& log) {
  const auto& facts = ev.facts;
  const auto& cands = ev.cands;
  std::vector<std::size_t> order(cands.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return cands[a].posterior_bulk > cands[b].posterior_bulk;
  });
  const bool any_container_fits =
      std::any_of(conts.begin(), conts.end(), [](const container_model& cm) { return cm.z <= 1.0; });
  int shown = 0;
  for (auto k : order) {
    const auto& c = cands[k];
    if (!c.has_bulk || shown >= 3) break;
    // Show what fits; when nothing does, show the nearest one so the reader sees the gap.
    if (c.z > z_unknown && (shown > 0 || any_container_fits)) break;
    const auto& f = facts[c.best_fact];
    std::string s = cited.cite(f.hit) + " " + fact_statement(c.name, f) + " (" + c.category +
                    (f.uncertain ? "; marked uncertain" : "") + "); a thick body of it gives \xCE\x93_f " +
                    fmt(c.best_gamma.lo, 3) +
                    (c.best_gamma.hi - c.best_gamma.lo > 5e-4 ? "\xE2\x80\x93" + fmt(c.best_gamma.hi, 3) : "") +
                    ": " + fit_words(c.z, c.best_gamma, mgx) + ".";
    log.step(s);
    ++shown;
  }
}

}  // namespace llmaterial::rag::detail
