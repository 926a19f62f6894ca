#pragma once
/// The knowledge documents shipped in kb_docs/, compiled into the binary.
#include <string_view>
#include <vector>

namespace llmaterial::pipeline {

struct builtin_document {
  std::string_view name;  ///< file name, e.g. "glass_vs_ceramic.md"
  std::string_view text;  ///< Markdown
};

const std::vector<builtin_document>& builtin_documents();

}  // namespace llmaterial::pipeline
