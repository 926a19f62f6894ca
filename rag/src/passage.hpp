#pragma once
// The matched passage of a hit (store.hpp: knowledge_store::mark_passages), from FTS5's
// highlight() output: a pure function so that it is tested without a store.
#include <cstddef>
#include <string_view>

#include "llmaterial/rag/store.hpp"

namespace llmaterial::rag::detail {

/// Open and close markers handed to highlight(); text controls that parse_document removes, so a
/// stored chunk never holds them.
inline constexpr char k_mark_open = '\x01';
inline constexpr char k_mark_close = '\x02';

/// `highlighted` is the chunk's text with each matched token between k_mark_open and
/// k_mark_close ("" when no query term occurs in it). When the text without the markers is not
/// exactly the chunk's text (it should always be) the chunk counts as unmatched.
matched_passage passage_of(const stored_chunk& chunk, std::string_view highlighted, std::size_t width);

}  // namespace llmaterial::rag::detail
