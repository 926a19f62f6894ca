#include <gtest/gtest.h>

#include "llmaterial/rag/identification.hpp"

using namespace llmaterial::rag;
using nlohmann::json;

namespace {

json valid_answer() {
  return json{{"material", "soda-lime glass"},
              {"category", "glass"},
              {"confidence", 0.72},
              {"candidates",
               {{{"material", "borosilicate glass"}, {"category", "glass"}, {"score", 0.4}},
                {{"material", "soda-lime glass"}, {"category", "glass"}, {"score", 0.8}}}},
              {"reasoning", {"1. ε_r 6.1 lies in the glass range [chunk 12].", "  ", "2. Not a conductor."}},
              {"cited_chunk_ids", {12, 15}}};
}

}  // namespace

TEST(Identification, CategoriesAreTheConventionList) {
  EXPECT_TRUE(is_category("metal"));
  EXPECT_TRUE(is_category("unknown"));
  EXPECT_TRUE(is_category("foam"));
  EXPECT_FALSE(is_category("stone"));
  EXPECT_FALSE(is_category("Metal"));
  EXPECT_FALSE(is_category(""));
}

TEST(Identification, SchemaRequiresEveryFieldAndListsTheCategories) {
  const json& s = answer_schema();
  EXPECT_EQ(s["type"], "object");
  EXPECT_EQ(s["additionalProperties"], false);
  const auto req = s["required"].get<std::vector<std::string>>();
  for (const char* k : {"material", "category", "confidence", "candidates", "reasoning", "cited_chunk_ids"})
    EXPECT_NE(std::find(req.begin(), req.end(), k), req.end()) << k;
  EXPECT_EQ(s["properties"]["category"]["enum"].size(), std::size(categories));
  EXPECT_EQ(s["properties"]["cited_chunk_ids"]["items"]["type"], "integer");
  // Strict structured output (OpenAI) wants every nested object closed and fully required too.
  const json& cand = s["properties"]["candidates"]["items"];
  EXPECT_EQ(cand["additionalProperties"], false);
  EXPECT_EQ(cand["required"].size(), 3u);
}

TEST(Identification, ValidAnswerFillsTheIdentification) {
  auto r = identification_from_answer(valid_answer(), {12, 15, 20});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->material, "soda-lime glass");
  EXPECT_EQ(r->category, "glass");
  EXPECT_DOUBLE_EQ(r->confidence, 0.72);
  ASSERT_EQ(r->candidates.size(), 2u);
  EXPECT_EQ(r->candidates[0].material, "soda-lime glass");  // sorted best first
  ASSERT_EQ(r->reasoning.size(), 2u);                        // blank step dropped
  ASSERT_EQ(r->citations.size(), 2u);
  EXPECT_EQ(r->citations[0].chunk_id, 12);
  EXPECT_EQ(r->citations[1].chunk_id, 15);
  EXPECT_TRUE(r->warnings.empty());
}

TEST(Identification, InventedChunkIdsAreDroppedWithAWarning) {
  json a = valid_answer();
  a["cited_chunk_ids"] = {12, 99, 12, 7.0};
  auto r = identification_from_answer(a, {12, 7});
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(r->citations.size(), 2u);  // 12 once, 7 (7.0 is an integer)
  EXPECT_EQ(r->citations[1].chunk_id, 7);
  ASSERT_EQ(r->warnings.size(), 1u);
  EXPECT_NE(r->warnings[0].find("99"), std::string::npos);
}

TEST(Identification, NoRetrievalMeansNoCitations) {
  json a = valid_answer();
  auto r = identification_from_answer(a, {});
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->citations.empty());
  EXPECT_EQ(r->warnings.size(), 1u);
}

TEST(Identification, BadCategoryNamesTheFieldAndTheChoices) {
  json a = valid_answer();
  a["category"] = "stone";
  auto r = identification_from_answer(a, {12});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_argument);
  EXPECT_NE(r.error().message.find("category 'stone' is not one of metal, glass"), std::string::npos)
      << r.error().message;
}

TEST(Identification, EachSchemaViolationIsNamed) {
  const auto problem = [](json a) {
    auto r = identification_from_answer(a, {12, 15});
    return r ? std::string("(accepted)") : r.error().message;
  };
  json a = valid_answer();
  a.erase("confidence");
  EXPECT_NE(problem(a).find("missing field 'confidence'"), std::string::npos);
  a = valid_answer();
  a["confidence"] = 72;
  EXPECT_NE(problem(a).find("'confidence' must be in [0, 1]"), std::string::npos) << problem(a);
  a = valid_answer();
  a["confidence"] = "high";
  EXPECT_NE(problem(a).find("'confidence' must be a number"), std::string::npos);
  a = valid_answer();
  a["material"] = "  ";
  EXPECT_NE(problem(a).find("'material' is empty"), std::string::npos);
  a = valid_answer();
  a["candidates"][1]["category"] = "rock";
  EXPECT_NE(problem(a).find("candidates[1].category"), std::string::npos) << problem(a);
  a = valid_answer();
  a["candidates"][0]["score"] = -0.1;
  EXPECT_NE(problem(a).find("candidates[0].score"), std::string::npos);
  a = valid_answer();
  a["reasoning"] = "one long string";
  EXPECT_NE(problem(a).find("'reasoning' must be an array"), std::string::npos);
  a = valid_answer();
  a["cited_chunk_ids"] = {"12"};
  EXPECT_NE(problem(a).find("cited_chunk_ids[0]' must be an integer"), std::string::npos);
  a = valid_answer();
  a["cited_chunk_ids"] = {12.5};
  EXPECT_NE(problem(a).find("must be an integer"), std::string::npos);
  a = valid_answer();
  a["verdict"] = "glass";
  EXPECT_NE(problem(a).find("unexpected field 'verdict'"), std::string::npos);
  a = valid_answer();
  a["candidates"][0]["why"] = "x";
  EXPECT_NE(problem(a).find("unexpected field 'candidates[0].why'"), std::string::npos) << problem(a);
  EXPECT_NE(problem(json::array()).find("must be a JSON object, got array"), std::string::npos);
}

TEST(Identification, ToJsonHasTheContractShape) {
  identification id;
  id.material = "PTFE";
  id.category = "plastic";
  id.confidence = 0.5;
  id.candidates = {{"PTFE", "plastic", 0.5}};
  id.reasoning = {"1. step [chunk 3]"};
  id.citations = {{"materials.md", 3, std::nullopt, "PTFE: ε_r 2.1"}, {"paper.pdf", 4, 2, "text"}};
  id.backend = "ollama";
  id.warnings = {"w"};
  const json j = to_json(id);
  for (const char* k : {"material", "category", "confidence", "candidates", "reasoning", "citations", "backend", "rag",
                        "warnings"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_TRUE(j["citations"][0]["page"].is_null());
  EXPECT_EQ(j["citations"][1]["page"], 2);
  EXPECT_EQ(j["citations"][0]["chunk_id"], 3);
  EXPECT_EQ(j["candidates"][0]["score"], 0.5);
  EXPECT_FALSE(j.contains("model"));
  EXPECT_FALSE(j.contains("thinking"));
  id.model = "qwen3:8b";
  id.thinking = "hmm";
  const json k = to_json(id);
  EXPECT_EQ(k["model"], "qwen3:8b");
  EXPECT_EQ(k["thinking"], "hmm");
}
