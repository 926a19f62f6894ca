// Stage 4 of the built-in reasoner (reasoner_internal.hpp): thin-wall container hypotheses. When
// the hint is a cylinder whose size matches a documented container, the object may be that
// container's wall, whose Γ_f is the slab reflection of the wall material over its documented
// thickness and the band (materials.md §4); and the step that says what that means here.
#include "reasoner_internal.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "llmaterial/physics/reflection.hpp"

namespace llmaterial::rag::detail {

using physics::cdouble;

namespace {

// Γ values a wall of this material can show: slab reflection over thickness and band.
void evaluate_container(container_model& c, const measured_gamma& mg, const value_range& wall_mm) {
  if (c.conductor) {
    c.gamma_min = conductor_gamma_lo;
    c.gamma_max = 1.0;
    c.likelihood = interval_likelihood(mg, conductor_gamma_lo, 1.0);
    c.z = interval_z(mg, conductor_gamma_lo, 1.0);
    return;
  }
  constexpr int n_d = 40;
  constexpr double freqs_hz[] = {60.5e9, 61.5e9, 62.5e9};
  const double eps_samples[] = {c.eps.lo, c.eps.mid(), c.eps.hi};
  double sum = 0;
  int n = 0;
  c.gamma_min = 1;
  c.gamma_max = 0;
  c.z = 1e9;
  for (double e : eps_samples) {
    const cdouble eps(std::max(1.0, e), -c.tan_delta * e);
    for (int i = 0; i < n_d; ++i) {
      const double d_mm = wall_mm.lo + (wall_mm.hi - wall_mm.lo) * (i + 0.5) / n_d;
      double rho = 0;
      for (double f : freqs_hz) rho += physics::slab_power_reflection(eps, d_mm * 1e-3, f);
      const double g = std::sqrt(rho / 3.0);
      c.gamma_min = std::min(c.gamma_min, g);
      c.gamma_max = std::max(c.gamma_max, g);
      sum += meas_pdf(mg, g);
      ++n;
    }
  }
  // widen each sample by the measurement only (the sample spread already covers the wall)
  c.likelihood = n ? sum / n : 0;
  c.z = interval_z(mg, c.gamma_min, c.gamma_max);
}

}  // namespace

bool size_matches(const std::optional<value_range>& r, double v) {
  if (!r) return true;  // the row does not say
  if (v <= 0) return false;
  return v >= r->lo * 0.85 && v <= r->hi * 1.15;
}

std::vector<container_model> container_hypotheses(const evidence& ev, const hint_cm& hint, const measured_gamma& mgx) {
  const auto& facts = ev.facts;
  const auto& cands = ev.cands;
  const auto& container_rows = ev.container_rows;
  std::vector<container_model> conts;
  if (hint.cylinder && hint.hollow.value_or(true)) {
    for (auto i : container_rows) {
      const auto& row = facts[i];
      if (!size_matches(row.diameter_cm, hint.diameter_cm) || !size_matches(row.height_cm, hint.height_cm)) continue;
      container_model cm;
      cm.fact = i;
      cm.name = display_name(row.material);
      cm.category = row.category.empty() ? "unknown" : row.category;
      cm.wall_name = display_name(row.wall_material.empty() ? row.material : row.wall_material);
      cm.conductor = false;
      const std::string wkey = detail::material_key(cm.wall_name);
      // The wall material's documented permittivity: same key, or one key containing the other.
      int best = -1;
      for (std::size_t k = 0; k < cands.size(); ++k) {
        const auto& ck = cands[k].key;
        const bool same = ck == wkey;
        const bool related = !same && !wkey.empty() && (ck.find(wkey) != std::string::npos || wkey.find(ck) != std::string::npos);
        if (same || (related && best < 0)) best = static_cast<int>(k);
        if (same) break;
      }
      cm.wall_candidate = best;
      if (row.conductor || (!row.eps && best >= 0 && cands[static_cast<std::size_t>(best)].conductor))
        cm.conductor = true;
      if (!cm.conductor && row.eps) {
        // The container row states its wall's permittivity itself.
        cm.eps = *row.eps;
        if (row.tan_delta) cm.tan_delta = row.tan_delta->mid();
        else if (row.eps_imag && row.eps->mid() > 0) cm.tan_delta = row.eps_imag->mid() / row.eps->mid();
      } else if (!cm.conductor) {
        // Bulk ε′ envelope and loss of the wall material (or of its category when not documented).
        std::vector<std::size_t> src;
        if (best >= 0) src = cands[static_cast<std::size_t>(best)].facts;
        else
          for (const auto& c : cands)
            if (c.category == cm.category) src.insert(src.end(), c.facts.begin(), c.facts.end());
        double lo = 1e9, hi = 0;
        std::vector<double> tans;
        for (auto fi : src) {
          const auto& f = facts[fi];
          if (!f.eps || f.apparent) continue;
          lo = std::min(lo, f.eps->lo);
          hi = std::max(hi, f.eps->hi);
          if (f.tan_delta) tans.push_back(f.tan_delta->mid());
          else if (f.eps_imag && f.eps->mid() > 0) tans.push_back(f.eps_imag->mid() / f.eps->mid());
        }
        if (hi <= 0) continue;  // no permittivity for this wall: cannot model it
        if (best < 0) {         // category-level: use the median rather than the whole envelope
          std::vector<double> mids;
          for (auto fi : src)
            if (facts[fi].eps && !facts[fi].apparent) mids.push_back(facts[fi].eps->mid());
          std::sort(mids.begin(), mids.end());
          const double med = mids[mids.size() / 2];
          lo = hi = med;
        }
        cm.eps = {lo, hi};
        if (!tans.empty()) {
          std::sort(tans.begin(), tans.end());
          cm.tan_delta = tans[tans.size() / 2];
        }
      }
      // A stated wall thickness (±10 %) replaces the documented range.
      const value_range wall = hint.wall_mm ? value_range{*hint.wall_mm * 0.9, *hint.wall_mm * 1.1} : *row.wall_mm;
      cm.wall_mm = wall;
      evaluate_container(cm, mgx, wall);
      conts.push_back(std::move(cm));
    }
  }
  return conts;
}

void thin_wall_step(const evidence& ev, const std::vector<container_model>& conts, const hint_cm& hint,
                    bool conductor_like, citation_order& cited, reasoning_log& log) {
  const auto& facts = ev.facts;
  if (!conts.empty()) {
    std::vector<std::string> names, fits, misfits;
    std::set<std::size_t> rows_hits;
    for (const auto& cm : conts) {
      names.push_back(cm.name);
      rows_hits.insert(facts[cm.fact].hit);
    }
    std::string where;
    for (auto h : rows_hits) where += (where.empty() ? "" : ", ") + cited.cite(h);
    for (const auto& cm : conts) {
      std::string w = cm.wall_name + " walls " + fmt_range(cm.wall_mm, 1) + " mm";
      if (cm.conductor) w = cm.wall_name + " (conductor)";
      const std::string rng = "\xCE\x93_f " + fmt(cm.gamma_min, 2) + "\xE2\x80\x93" + fmt(cm.gamma_max, 2);
      if (cm.z <= 1.0) fits.push_back(w + " (" + rng + ")");
      else misfits.push_back(w + " (" + rng + ")");
    }
    std::string s = "The geometry is " + describe_geometry(hint) + ", the size of " + join(names, ", ") +
                    " " + where + ".";
    if (conductor_like) {
      s += fits.empty() ? " None of them is a metal container."
                        : " Of these, a metal one explains a conductor: " + join(fits, "; ") + ".";
    } else {
      s += " If it is one of these thin-walled containers, the reading is the wall's slab resonance rather than "
           "the bulk permittivity.";
      if (!fits.empty()) s += " Walls that can produce the measured \xCE\x93_f: " + join(fits, "; ") + ".";
      if (!misfits.empty()) s += " Walls that cannot: " + join(misfits, "; ") + ".";
    }
    log.step(s);
  } else if (hint.cylinder && !ev.container_rows.empty()) {
    log.step("The geometry is " + describe_geometry(hint) +
             "; no documented container has that size, so it is treated as a solid body.");
  } else if (hint.cylinder) {
    log.step("The geometry is " + describe_geometry(hint) +
             "; if it is a thin-walled container its reading may be a wall resonance rather than the bulk "
             "permittivity (no retrieved chunk describes containers of this size).");
  }
}

}  // namespace llmaterial::rag::detail
