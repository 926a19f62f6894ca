// Facts from Markdown table rows (fact_extraction_internal.hpp parse_table): columns recognised
// by their headers, one fact per row that names a material, container rows with their sizes.
#include "fact_extraction_internal.hpp"

#include <algorithm>
#include <string>

namespace llmaterial::rag::detail {

namespace {

enum class column_role {
  none, not_material, material, category, eps, apparent, eps_imag, loss, rho, gamma, conductivity, wall, diameter,
  height, wall_material, frequency, source, notes
};

column_role role_of_header(std::string_view h) {
  h = trim(h);
  if (contains(h, "wall material")) return column_role::wall_material;
  if (contains(h, "thickness") || (contains(h, "wall") && contains(h, "mm"))) return column_role::wall;
  if (contains(h, "diameter")) return column_role::diameter;
  if (contains(h, "height")) return column_role::height;
  if (contains(h, "categor") || h == "class" || h == "cat." || h == "cat") return column_role::category;
  if (contains(h, "apparent") || contains(h, "eps_app")) return column_role::apparent;
  if (contains(h, "eps''") || contains(h, "imag") || contains(h, "loss factor")) return column_role::eps_imag;
  if (contains(h, "loss") || contains(h, "tan delta") || contains(h, "tan d")) return column_role::loss;
  if (contains(h, "conductivity") || h == "sigma" || contains(h, "sigma (s/m)")) return column_role::conductivity;
  // ρ in dB, 1 − ρ, differences: not a reflection coefficient
  const bool derived = contains(h, "db") || contains(h, "1 -") || contains(h, "1-") || contains(h, "delta") ||
                       contains(h, "diff") || contains(h, "error") || contains(h, "ratio");
  if ((contains(h, "gamma") || contains(h, "fresnel")) && !derived) return column_role::gamma;
  if ((contains(h, "rho") || contains(h, "reflection") || contains(h, "reflectance") || contains(h, "reflectivity")) &&
      !derived)
    return column_role::rho;
  if (derived && (contains(h, "rho") || contains(h, "gamma") || contains(h, "reflect"))) return column_role::not_material;
  if (h == "f" || h.rfind("f (", 0) == 0 || contains(h, "frequency") || contains(h, "f (ghz)")) return column_role::frequency;
  if (contains(h, "permittivity") || contains(h, "dielectric constant") || contains(h, "epsilon") ||
      contains(h, "eps"))
    return column_role::eps;
  if (contains(h, "material") || contains(h, "substance") || contains(h, "medium") || h == "name" ||
      contains(h, "container") || contains(h, "object") || contains(h, "tissue") || h == "item")
    return column_role::material;
  if (contains(h, "source") || contains(h, "reference") || contains(h, "prov")) return column_role::source;
  if (h == "model" || h == "quantity" || h == "parameter" || h == "symbol" || h == "key" || h == "id" || h == "t" ||
      contains(h, "formula") || contains(h, "equation"))
    return column_role::not_material;
  if (contains(h, "note") || contains(h, "comment") || contains(h, "remark")) return column_role::notes;
  return column_role::none;
}

std::vector<std::string_view> split_cells(std::string_view line) {
  line = trim(line);
  if (!line.empty() && line.front() == '|') line.remove_prefix(1);
  if (!line.empty() && line.back() == '|') line.remove_suffix(1);
  std::vector<std::string_view> cells;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i == line.size() || (line[i] == '|' && (i == 0 || line[i - 1] != '\\'))) {
      cells.push_back(trim(line.substr(start, i - start)));
      start = i + 1;
    }
  }
  return cells;
}

bool is_separator_row(const std::vector<std::string_view>& cells) {
  if (cells.empty()) return false;
  for (auto c : cells) {
    if (c.empty()) return false;
    for (char ch : c)
      if (ch != '-' && ch != ':' && ch != ' ') return false;
  }
  return true;
}

// "tan delta 0.01-0.04", "eps'' 19.7" inside a loss cell.
std::optional<value_range> value_after_marker(std::string_view lower, std::string_view marker) {
  const std::size_t p = lower.find(marker);
  if (p == std::string_view::npos) return std::nullopt;
  std::size_t i = p + marker.size();
  const std::size_t limit = std::min(lower.size(), i + 24);
  while (i < limit && (lower[i] == ' ' || lower[i] == '=' || lower[i] == '~' || lower[i] == ':' || lower[i] == '(' ||
                       lower[i] == '\'' || lower[i] == '"'))
    ++i;
  if (lower.compare(i, 5, "about") == 0) i += 5;
  while (i < limit && lower[i] == ' ') ++i;
  if (!number_can_start(lower, i) && !(i < lower.size() && is_digit(lower[i]))) return std::nullopt;
  if (auto v = value_at(lower, i, true)) return v->range;
  return std::nullopt;
}

std::optional<value_range> conductivity_in(std::string_view lower) {
  // a number followed by "s/m"
  for (std::size_t i = 0; i < lower.size(); ++i) {
    if (!number_can_start(lower, i)) continue;
    auto n = read_number(lower, i);
    if (!n) continue;
    std::size_t j = n->end;
    while (j < lower.size() && lower[j] == ' ') ++j;
    if (lower.compare(j, 3, "s/m") == 0) return value_range{n->value, n->value};
    i = n->end;
  }
  return std::nullopt;
}

bool says_conductor(std::string_view lower) {
  return has_word(lower, "conductor") || has_word(lower, "pec") || has_word(lower, "inf") ||
         has_word(lower, "metal") || has_word(lower, "metallic");
}

bool has_year(std::string_view s) {
  for (std::size_t i = 0; i + 4 <= s.size(); ++i) {
    if (!(s[i] == '1' || s[i] == '2') || !is_digit(s[i + 1]) || !is_digit(s[i + 2]) || !is_digit(s[i + 3])) continue;
    const bool left = i == 0 || !is_word(s[i - 1]);
    const bool right = i + 4 == s.size() || !is_digit(s[i + 4]);
    const int y = (s[i] - '0') * 1000 + (s[i + 1] - '0') * 100 + (s[i + 2] - '0') * 10 + (s[i + 3] - '0');
    if (left && right && y >= 1900 && y <= 2099) return true;
  }
  return false;
}

}  // namespace

void parse_table(const folded& f, const std::vector<std::pair<std::size_t, std::size_t>>& lines,
                 const std::string& context_category, std::size_t hit_index, std::vector<material_fact>& out) {
  if (lines.size() < 3) return;
  auto line_of = [&](const std::string& s, std::size_t k) {
    return std::string_view(s).substr(lines[k].first, lines[k].second - lines[k].first);
  };
  const auto header_lower = split_cells(line_of(f.lower, 0));
  if (!is_separator_row(split_cells(line_of(f.lower, 1)))) return;
  std::vector<column_role> roles(header_lower.size(), column_role::none);
  int material_col = -1;
  bool has_value_col = false, has_wall = false;
  std::string wall_header, diameter_header, height_header;
  for (std::size_t c = 0; c < header_lower.size(); ++c) {
    roles[c] = role_of_header(header_lower[c]);
    if (roles[c] == column_role::material && material_col < 0) material_col = static_cast<int>(c);
    if (roles[c] == column_role::eps || roles[c] == column_role::apparent || roles[c] == column_role::rho ||
        roles[c] == column_role::gamma || roles[c] == column_role::conductivity || roles[c] == column_role::category)
      has_value_col = true;
    if (roles[c] == column_role::wall) {
      has_wall = true;
      wall_header = std::string(header_lower[c]);
    }
    if (roles[c] == column_role::diameter) diameter_header = std::string(header_lower[c]);
    if (roles[c] == column_role::height) height_header = std::string(header_lower[c]);
  }
  // No header names the material: the first column does, unless it holds the values itself.
  if (material_col < 0 && !roles.empty() && roles[0] == column_role::none) {
    material_col = 0;
    roles[0] = column_role::material;
  }
  if (material_col < 0 || (!has_value_col && !has_wall)) return;
  const bool first_col_is_wall = contains(header_lower[static_cast<std::size_t>(material_col)], "wall") ||
                                 contains(header_lower[static_cast<std::size_t>(material_col)], "slab") ||
                                 contains(header_lower[static_cast<std::size_t>(material_col)], "layer");

  auto length_scale = [](const std::string& header, double default_scale) {
    // to the unit of the field (mm for walls, cm for sizes)
    if (contains(header, "(um)")) return default_scale * 1e-3;
    if (contains(header, "(mm)")) return default_scale;
    if (contains(header, "(cm)")) return default_scale * 10.0;
    if (contains(header, "(m)")) return default_scale * 1000.0;
    return 1.0;
  };
  const double wall_scale = wall_header.empty() ? 1.0 : length_scale(wall_header, 1.0);  // → mm
  const double dia_scale = diameter_header.empty() ? 1.0 : length_scale(diameter_header, 0.1);  // → cm
  const double hgt_scale = height_header.empty() ? 1.0 : length_scale(height_header, 0.1);

  for (std::size_t k = 2; k < lines.size(); ++k) {
    const auto cells_plain = split_cells(line_of(f.plain, k));
    const auto cells_lower = split_cells(line_of(f.lower, k));
    if (cells_lower.size() != cells_plain.size() || static_cast<int>(cells_lower.size()) <= material_col) continue;
    material_fact fact;
    fact.from_table = true;
    fact.hit = hit_index;
    fact.material = clean_name(cells_plain[static_cast<std::size_t>(material_col)]);
    fact.key = material_key(fact.material);
    if (fact.key.empty() || fact.key == "-" || fact.key == "--" || fact.key == "same" || fact.key == "ditto") continue;
    if (is_digit(fact.key.front()) || fact.key.front() == '.' || has_year(fact.key)) continue;  // "2.4", "Liebe 1991"
    bool any_recall = false;
    std::string row_lower(line_of(f.lower, k));
    any_recall = marks_uncertain(row_lower);
    const std::string_view name_lower = cells_lower[static_cast<std::size_t>(material_col)];
    // A wall, slab, layer or anything with a thickness: the values describe that layer, not the bulk.
    // (judged on the name without its parenthetical: "PET (bottles, film)" is bulk PET)
    const std::string& nk = fact.key;
    fact.thin_wall_example = names_a_wall(name_lower) || mentions_thickness(nk) || first_col_is_wall ||
                             has_word(nk, "wall") || has_word(nk, "slab") || has_word(nk, "layer") ||
                             has_word(nk, "film") || has_word(nk, "shell") || has_word(nk, "coating");

    for (std::size_t c = 0; c < cells_lower.size() && c < roles.size(); ++c) {
      const std::string_view cell = cells_lower[c];
      if (cell.empty() || cell == "-" || cell == "--") continue;
      switch (roles[c]) {
        case column_role::category: {
          const std::string cat = category_from_text(cell);
          if (!cat.empty()) fact.category = cat;
          break;
        }
        case column_role::eps: {
          if (says_conductor(cell)) {  // "conductor (PEC)", "-> PEC (eps = 1 - j sigma/...)"
            fact.conductor = true;
            break;
          }
          if (auto v = scan_value(cell, 0, cell.size(), false)) {
            if (contains(cell, "apparent")) fact.apparent = v->range;
            else fact.eps = v->range;
            if (v->imag) fact.eps_imag = value_range{*v->imag, *v->imag};
          }
          if (!fact.tan_delta)
            if (auto t = value_after_marker(cell, "tan delta")) fact.tan_delta = t;
          break;
        }
        case column_role::apparent:
          if (auto v = scan_value(cell, 0, cell.size(), false)) fact.apparent = v->range;
          break;
        case column_role::eps_imag:
          if (auto t = value_after_marker(cell, "tan delta")) fact.tan_delta = t;  // "eps'' (or tan delta)"
          else if (auto v = scan_value(cell, 0, cell.size(), false)) fact.eps_imag = v->range;
          break;
        case column_role::frequency:
          // Values measured far below 60 GHz may not hold there (polymers do, water does not).
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.hi < 20) any_recall = true;
          break;
        case column_role::loss: {
          if (auto t = value_after_marker(cell, "tan delta")) fact.tan_delta = t;
          else if (auto t2 = value_after_marker(cell, "tan d")) fact.tan_delta = t2;
          else if (auto t3 = value_after_marker(cell, "loss tangent")) fact.tan_delta = t3;
          if (auto e = value_after_marker(cell, "eps''")) fact.eps_imag = e;
          if (auto s = conductivity_in(cell); s && s->lo >= 1e4) fact.conductor = true;
          const std::string_view h = header_lower[c];
          if (!fact.tan_delta && !fact.eps_imag && (contains(h, "tan") || contains(h, "eps''"))) {
            if (auto v = scan_value(cell, 0, cell.size(), false)) {
              if (contains(h, "tan")) fact.tan_delta = v->range;
              else fact.eps_imag = v->range;
            }
          }
          break;
        }
        case column_role::rho:
          if (auto v = scan_value(cell, 0, cell.size(), false); v && v->range.hi <= 1.0 && v->range.lo >= 0)
            fact.rho = v->range;
          break;
        case column_role::gamma:
          if (auto v = scan_value(cell, 0, cell.size(), false); v && v->range.hi <= 1.0 && v->range.lo >= 0)
            fact.rho = value_range{v->range.lo * v->range.lo, v->range.hi * v->range.hi};
          break;
        case column_role::conductivity: {
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo >= 1e4) fact.conductor = true;
          if (says_conductor(cell)) fact.conductor = true;
          break;
        }
        case column_role::wall:
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo > 0)
            fact.wall_mm = value_range{v->range.lo * wall_scale, v->range.hi * wall_scale};
          break;
        case column_role::diameter:
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo > 0)
            fact.diameter_cm = value_range{v->range.lo * dia_scale, v->range.hi * dia_scale};
          break;
        case column_role::height:
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo > 0)
            fact.height_cm = value_range{v->range.lo * hgt_scale, v->range.hi * hgt_scale};
          break;
        case column_role::wall_material:
          fact.wall_material = clean_name(cells_plain[c]);
          break;
        case column_role::notes:
          if (!fact.apparent) {
            const std::size_t p = cell.find("apparent");
            if (p != std::string_view::npos) {
              std::size_t q = p + 8;
              for (std::string_view w : {" permittivity", " eps_r", " eps"})
                if (cell.compare(q, w.size(), w) == 0) q += w.size();
              while (q < cell.size() && (cell[q] == ' ' || cell[q] == '~' || cell[q] == '=' || cell[q] == 'r' ||
                                         cell[q] == '_'))
                ++q;
              for (std::string_view w : {"about ", "around ", "approximately ", "of about ", "of "})
                if (cell.compare(q, w.size(), w) == 0) q += w.size();
              if (number_can_start(cell, q))
                if (auto v = value_at(cell, q, false)) fact.apparent = v->range;
            }
          }
          if (says_conductor(cell) && has_word(cell, "conductor") && !contains(cell, "not a conductor") &&
              !contains(cell, "conductor-like"))
            fact.conductor = fact.conductor || fact.category == "metal";
          break;
        default:
          break;
      }
    }
    // A container table: its wall column gives the thickness of the row's container.
    if (has_wall && fact.wall_mm && fact.wall_material.empty()) fact.wall_material = fact.material;
    if (fact.rho && fact.rho->lo >= 0.98 && !fact.eps) fact.conductor = true;
    if (fact.eps_imag && fact.eps_imag->lo >= 1000) fact.conductor = true;  // σ/ωε₀ of a metal
    if (fact.conductor) {
      fact.eps.reset();
      fact.eps_imag.reset();
      fact.apparent.reset();
    }
    if (fact.category.empty()) fact.category = category_from_name(name_lower);
    if (fact.category.empty()) fact.category = context_category;
    if (fact.conductor && fact.category.empty()) fact.category = "metal";
    if (fact.category == "metal" && !fact.eps && !fact.apparent && !fact.wall_mm) fact.conductor = true;
    fact.uncertain = any_recall;
    fact.evidence = shorten(f.quote(lines[k].first, lines[k].second), 300);
    fact.offset = f.origin(lines[k].first);
    if (fact.has_dielectric_value() || fact.conductor || fact.wall_mm || !fact.category.empty())
      out.push_back(std::move(fact));
  }
}

}  // namespace llmaterial::rag::detail
