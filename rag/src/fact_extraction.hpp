#pragma once
// Material facts read from retrieved text (private to llmaterial_rag; used by the built-in
// reasoner and its tests).
//
// A fact is one statement about one named material: a relative permittivity (value or range, bulk
// or apparent), its loss, a half-space reflection coefficient, a conductor statement, a category,
// or — for containers — a wall thickness with the container's size. Facts come from Markdown table
// rows (columns recognised by their headers) and from sentences ("X has a relative permittivity of
// about 5 to 7", "the permittivity of X is 2.3", "X (ε_r ≈ 3.0)", "X, a ceramic, has ...",
// "X is a good conductor"). Nothing here knows any material: it reads whatever the text names.
#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/rag/store.hpp"

namespace llmaterial::rag::detail {

struct value_range {
  double lo = 0;
  double hi = 0;
  double mid() const { return 0.5 * (lo + hi); }
};

struct material_fact {
  std::string material;  ///< as written, without parentheticals ("soda-lime glass")
  std::string key;       ///< lower-case grouping key ("soda-lime glass")
  std::string category;  ///< one of rag::categories (never "unknown"), or empty when not stated

  std::optional<value_range> eps;        ///< ε′ of the bulk material
  std::optional<value_range> eps_imag;   ///< ε″ (loss factor)
  std::optional<value_range> tan_delta;  ///< loss tangent
  std::optional<value_range> apparent;   ///< apparent (lossless-equivalent) permittivity of a half-space
  std::optional<value_range> rho;        ///< half-space power reflection coefficient ρ₀ = |Γ₀|²
  bool conductor = false;                ///< the text says it is a conductor / metal / PEC

  // Containers (a table with a wall-thickness column): the row names a container.
  std::optional<value_range> wall_mm;
  std::optional<value_range> diameter_cm;
  std::optional<value_range> height_cm;
  std::string wall_material;  ///< "soda-lime glass" (empty: the row's material is the wall's)

  bool uncertain = false;          ///< marked RECALL / uncertain / unverified / "?"
  bool thin_wall_example = false;  ///< the value belongs to a wall or slab of given thickness, not the bulk
  bool from_table = false;

  std::size_t hit = 0;    ///< index of the hit (chunk) it came from
  std::string evidence;   ///< the row or sentence, cleaned and shortened
  std::size_t offset = 0; ///< byte offset of that row or sentence in the chunk's text (for its page)

  bool has_dielectric_value() const { return eps || apparent || rho; }
  bool is_container() const { return wall_mm.has_value() && !thin_wall_example; }
};

/// Maps a word or phrase to one of rag::categories (plural forms and synonyms: "metals",
/// "masonry", "stone", "rubber", "tissue", "polymer", ...); empty when none is named or when the
/// phrase names more than one.
std::string category_from_text(std::string_view text);

/// The grouping key of a material name: lower case, parentheticals and everything after the first
/// comma removed, leading articles dropped ("The PTFE (Teflon)" → "ptfe").
std::string material_key(std::string_view name);

/// Facts of one chunk text (Markdown or plain text); `hit_index` is copied into every fact.
std::vector<material_fact> extract_facts(std::string_view text, std::size_t hit_index = 0);

/// Facts of all hits, in hit order.
std::vector<material_fact> extract_facts(std::span<const hit> hits);

}  // namespace llmaterial::rag::detail
