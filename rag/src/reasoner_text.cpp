// Formatting for the built-in reasoner's steps (reasoner_internal.hpp): numbers, permittivities,
// ranges, material names, the geometry hint.
#include "reasoner_internal.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace llmaterial::rag::detail {

std::string fmt(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string fmt_eps(double v) {
  if (!std::isfinite(v)) return "inf";
  return fmt(v, v < 10 ? 2 : (v < 100 ? 1 : 0));
}

std::string fmt_range(const value_range& r, int decimals) {
  auto one = [&](double x) { return decimals < 0 ? fmt_eps(x) : fmt(x, decimals); };
  if (std::abs(r.hi - r.lo) <= 1e-12 * std::max(1.0, std::abs(r.lo))) return one(r.lo);
  return one(r.lo) + "\xE2\x80\x93" + one(r.hi);  // en dash
}

std::string fmt_sci(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

std::string display_name(const std::string& s) {
  if (s.size() >= 2 && s[0] >= 'A' && s[0] <= 'Z' && s[1] >= 'a' && s[1] <= 'z') {
    std::string out = s;
    out[0] = static_cast<char>(out[0] - 'A' + 'a');
    return out;
  }
  return s;
}

std::string shorten_utf8(const std::string& s, std::size_t n) {
  if (s.size() <= n) return s;
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;
  return s.substr(0, n) + "...";
}

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) out += sep;
    out += v[i];
  }
  return out;
}

std::string describe_geometry(const hint_cm& h) {
  if (h.shape.empty()) return "no geometry hint";
  if (h.shape == "cylinder" && h.cylinder)
    return "a cylinder " + fmt(h.diameter_cm, 1) + " cm across and " + fmt(h.height_cm, 1) + " cm tall";
  if (h.shape == "sphere") return "a sphere " + fmt(h.diameter_cm, 1) + " cm across";
  if (h.shape == "box")
    return "a box " + fmt(100 * h.g->width_m, 1) + " \xC3\x97 " + fmt(100 * h.g->height_m, 1) + " \xC3\x97 " +
           fmt(100 * h.g->depth_m, 1) + " cm";
  if (h.shape == "plate") return "a plate " + fmt(h.diameter_cm, 1) + " \xC3\x97 " + fmt(h.height_cm, 1) + " cm";
  return "a " + h.shape;
}

}  // namespace llmaterial::rag::detail
