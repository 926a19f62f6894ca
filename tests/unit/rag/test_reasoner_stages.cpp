// The built-in reasoner's stages on their own (rag/src/reasoner_internal.hpp): grouping facts into
// candidates, the container size match, the citation order, and the posterior's normalisation.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "../../../rag/src/reasoner_internal.hpp"

using namespace llmaterial::rag;
using namespace llmaterial::rag::detail;

namespace {

material_fact bulk_fact(std::string material, double eps_lo, double eps_hi, std::size_t hit_index,
                        std::string category = "", bool from_table = false) {
  material_fact f;
  f.material = material;
  f.key = material_key(material);
  f.category = std::move(category);
  f.eps = value_range{eps_lo, eps_hi};
  f.hit = hit_index;
  f.from_table = from_table;
  return f;
}

}  // namespace

TEST(ReasonerStages, CollectCandidatesGroupsByKeyAndTakesTheTableName) {
  std::vector<material_fact> facts;
  facts.push_back(bulk_fact("Porcelain", 5.0, 7.0, 0));
  facts.push_back(bulk_fact("porcelain", 5.5, 6.5, 2, "ceramic", /*from_table=*/true));
  facts.push_back(bulk_fact("PTFE", 2.0, 2.1, 1, "plastic"));
  material_fact wall_example = bulk_fact("soda-lime glass", 6.0, 7.0, 3, "glass");
  wall_example.thin_wall_example = true;  // a wall's value, not the bulk material's
  facts.push_back(wall_example);

  const evidence ev = collect_candidates(facts);
  ASSERT_EQ(ev.cands.size(), 2u);
  EXPECT_EQ(ev.cands[0].key, "porcelain");
  EXPECT_EQ(ev.cands[0].facts.size(), 2u);
  EXPECT_EQ(ev.cands[0].category, "ceramic");
  EXPECT_TRUE(ev.cands[0].name_from_table);
  EXPECT_EQ(ev.cands[1].category, "plastic");
  EXPECT_EQ(ev.facts.size(), 4u);  // every fact is kept (the count is reported)
  EXPECT_EQ(ev.hits_with_facts, (std::set<std::size_t>{0, 1, 2}));
  EXPECT_TRUE(ev.container_rows.empty());
}

TEST(ReasonerStages, SizeMatchesWithinFifteenPercentAndRowsWithoutASize) {
  const std::optional<value_range> cup = value_range{7.0, 9.0};
  EXPECT_TRUE(size_matches(cup, 8.0));
  EXPECT_TRUE(size_matches(cup, 7.0 * 0.86));
  EXPECT_FALSE(size_matches(cup, 7.0 * 0.84));
  EXPECT_TRUE(size_matches(cup, 9.0 * 1.14));
  EXPECT_FALSE(size_matches(cup, 9.0 * 1.16));
  EXPECT_FALSE(size_matches(cup, 0.0));  // the hint has no such dimension
  EXPECT_TRUE(size_matches(std::nullopt, 0.0));
}

TEST(ReasonerStages, CitationOrderIsFirstUse) {
  std::vector<hit> hits(3);
  hits[0].chunk.id = 40;
  hits[1].chunk.id = 7;
  hits[2].chunk.id = 12;
  citation_order cited{hits, {}};
  EXPECT_EQ(cited.cite(2), "[chunk 12]");
  EXPECT_EQ(cited.cite(0), "[chunk 40]");
  EXPECT_EQ(cited.cite(2), "[chunk 12]");
  EXPECT_EQ(cited.used, (std::vector<std::size_t>{2, 0}));
}

TEST(ReasonerStages, PosteriorSumsToOneWithTheUndocumentedShare) {
  std::vector<candidate_model> cands(2);
  cands[0].key = cands[0].name = "porcelain";
  cands[0].category = "ceramic";
  cands[0].has_bulk = true;
  cands[0].likelihood = 8.0;  // beats the undocumented prior (3, flat likelihood)
  cands[0].z = 0.0;
  cands[1].key = cands[1].name = "ptfe";
  cands[1].category = "plastic";
  cands[1].has_bulk = true;
  cands[1].likelihood = 1.0;
  cands[1].z = 1.5;
  std::vector<container_model> conts;
  const posterior post = compute_posterior(cands, conts, hint_cm{});

  ASSERT_EQ(post.table.size(), 3u);
  EXPECT_EQ(post.table.front().name, "porcelain");
  EXPECT_EQ(post.table[1].name, post.undocumented_name);
  EXPECT_EQ(post.best_cat, "ceramic");
  EXPECT_DOUBLE_EQ(post.total, 8.0 + 1.0 + undocumented_prior);
  EXPECT_DOUBLE_EQ(post.best_z, 0.0);
  const double sum = std::accumulate(post.table.begin(), post.table.end(), 0.0,
                                     [](double s, const scored& e) { return s + e.score; });
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_NEAR(post.by_category.at("unknown"), undocumented_prior / post.total, 1e-12);
}
