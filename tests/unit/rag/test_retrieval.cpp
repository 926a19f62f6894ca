// The builtin embedder, FTS5 BM25, vector and hybrid (RRF) ranking on a small materials corpus.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <thread>

#include "llmaterial/rag/store.hpp"
#include "pdf_writer.hpp"

using namespace llmaterial::rag;

namespace {

std::span<const std::byte> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

double dot(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}

// The kind of content kb_docs will hold: sections per class, permittivity tables, prose.
const char* k_dielectrics = R"md(# Dielectric properties at 60 GHz

All values are relative permittivity at 57–64 GHz unless noted; ρ₀ is the normal-incidence power reflectance.

## Glass

Window (soda-lime) glass has a relative permittivity of 6.3 with a loss tangent of 0.04 at 60 GHz. Borosilicate
glass is lower, about 4.0 to 4.5. Glass fully overlaps ceramics in permittivity, so amplitude alone cannot separate them.

## Ceramics

Porcelain and stoneware (glazed ceramic tableware) have a relative permittivity of 5 to 7, nominally 6, with a loss
tangent between 0.005 and 0.02. A porcelain cup reflects about 17 % of the incident power at normal incidence.

| material | ε′ | tan δ | ρ₀ |
|---|---|---|---|
| porcelain | 6.0 | 0.01 | 0.18 |
| alumina 99.5 % | 9.8 | 0.0001 | 0.27 |
| marble | 7.07 | 0.010 | 0.21 |

## Plastics

PTFE has a permittivity of 2.05 and HDPE 2.34; PMMA (acrylic) is 2.61 and nylon about 3.0 at millimetre waves.

## Water and biological tissue

Pure water at 20 °C has ε = 10.9 − j19.7 at 60 GHz, a strongly lossy dielectric; human skin is about 8 − j11.

## Metals

Aluminium, copper and steel behave as perfect conductors at 60 GHz: Γ ≈ −1 and ρ₀ above 0.99.
)md";

const char* k_radar = R"md(# Radar measurement notes

## Calibration

A metal sphere of known radius gives the radar constant. Measure it at the same range as the target.

## Geometry

The incidence angle matters: flat plates tilted away from the radar return little power. Spheres and cylinders have a
specular point at normal incidence whatever their position.
)md";

class retrieval_test : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = knowledge_store::open(":memory:");
    ASSERT_TRUE(s) << s.error().message;
    store_ = std::make_unique<knowledge_store>(std::move(*s));
    chunk_options small;  // one section per chunk, as in the shipped documents
    small.target_chars = 300;
    small.max_chars = 700;
    for (auto [text, name] : {std::pair{k_dielectrics, "dielectrics.md"}, std::pair{k_radar, "radar.md"}}) {
      auto r = store_->add_document(bytes_of(text), name, *emb_, true, small);
      ASSERT_TRUE(r) << r.error().message;
    }
  }
  std::unique_ptr<embedder> emb_ = make_builtin_embedder();
  std::unique_ptr<knowledge_store> store_;
};

bool is_porcelain_chunk(const hit& h) {
  return h.chunk.heading_path == "Dielectric properties at 60 GHz > Ceramics" &&
         h.chunk.text.find("porcelain") != std::string::npos;
}

}  // namespace

TEST(BuiltinEmbedder, IsDeterministicNormalisedAndSized) {
  auto a = make_builtin_embedder(512);
  auto b = make_builtin_embedder(512);
  EXPECT_EQ(a->model(), "builtin-hash-ngram-v1");
  EXPECT_EQ(a->dimension(), 512);
  const std::vector<std::string> texts = {"Porcelain has a permittivity of 6 at 60 GHz.", "", "!!! ---",
                                          "\xCE\xB5 = 6.3 for glass"};
  auto va = a->embed(texts);
  auto vb = b->embed(texts);
  ASSERT_TRUE(va && vb);
  ASSERT_EQ(va->size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    ASSERT_EQ((*va)[i].size(), 512u);
    EXPECT_EQ((*va)[i], (*vb)[i]);  // bit-identical across instances
  }
  EXPECT_NEAR(dot((*va)[0], (*va)[0]), 1.0, 1e-5);
  EXPECT_NEAR(dot((*va)[3], (*va)[3]), 1.0, 1e-5);
  EXPECT_EQ(dot((*va)[1], (*va)[1]), 0.0);  // no words: the zero vector
  EXPECT_EQ(dot((*va)[2], (*va)[2]), 0.0);
  auto small = make_builtin_embedder(64)->embed(std::vector<std::string>{"x y"});
  EXPECT_EQ(small->front().size(), 64u);
  EXPECT_THROW(make_builtin_embedder(0), std::invalid_argument);
}

TEST(BuiltinEmbedder, CaseAndInflectionAreClose) {
  auto e = make_builtin_embedder();
  auto v = e->embed(std::vector<std::string>{"relative permittivity of porcelain", "Relative Permittivities of PORCELAIN",
                                             "loss tangent of copper wiring"});
  ASSERT_TRUE(v);
  EXPECT_GT(dot((*v)[0], (*v)[1]), 0.6);
  EXPECT_LT(dot((*v)[0], (*v)[2]), 0.3);
  EXPECT_GT(dot((*v)[0], (*v)[1]), dot((*v)[0], (*v)[2]) + 0.3);
}

TEST(BuiltinEmbedder, IsThreadSafe) {
  auto e = make_builtin_embedder();
  std::vector<std::string> texts;
  for (int i = 0; i < 50; ++i) texts.push_back("sample " + std::to_string(i) + " of glass and porcelain at 60 GHz");
  const auto expected = *e->embed(texts);
  std::vector<std::thread> threads;
  std::atomic<int> mismatches{0};
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&] {
      for (int rep = 0; rep < 20; ++rep)
        if (*e->embed(texts) != expected) ++mismatches;
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(mismatches.load(), 0);
}

TEST_F(retrieval_test, Bm25RanksThePorcelainChunkFirst) {
  auto hits = store_->search_bm25("permittivity of porcelain at 60 GHz", 5);
  ASSERT_TRUE(hits) << hits.error().message;
  ASSERT_FALSE(hits->empty());
  EXPECT_TRUE(is_porcelain_chunk(hits->front())) << hits->front().chunk.text;
  for (std::size_t i = 0; i < hits->size(); ++i) {
    EXPECT_EQ((*hits)[i].bm25_rank, int(i) + 1);
    ASSERT_TRUE((*hits)[i].bm25);
    if (i) { EXPECT_LE(*(*hits)[i - 1].bm25, *(*hits)[i].bm25); }  // bm25(): lower is better
  }
  EXPECT_EQ(hits->front().chunk.document, "dielectrics.md");
  EXPECT_EQ(hits->front().chunk.page_start, 1);
  EXPECT_FALSE(hits->front().vector_rank);
}

TEST_F(retrieval_test, VectorRanksThePorcelainChunkFirst) {
  auto qv = emb_->embed(std::vector<std::string>{"permittivity of porcelain at 60 GHz"});
  auto hits = store_->search_vector(qv->front(), 5);
  ASSERT_TRUE(hits) << hits.error().message;
  ASSERT_EQ(hits->size(), 5u);
  EXPECT_TRUE(is_porcelain_chunk(hits->front())) << hits->front().chunk.text;
  for (std::size_t i = 0; i < hits->size(); ++i) {
    EXPECT_EQ((*hits)[i].vector_rank, int(i) + 1);
    if (i) { EXPECT_GE(*(*hits)[i - 1].cosine, *(*hits)[i].cosine); }
  }
  // the reported cosine is exact, not the int8 approximation
  auto cv = emb_->embed(std::vector<std::string>{hits->front().chunk.text});
  EXPECT_NEAR(*hits->front().cosine, dot(qv->front(), cv->front()), 1e-6);
}

TEST_F(retrieval_test, HybridRanksThePorcelainChunkFirst) {
  auto hits = hybrid_search(*store_, *emb_, "permittivity of porcelain at 60 GHz");
  ASSERT_TRUE(hits) << hits.error().message;
  ASSERT_FALSE(hits->empty());
  EXPECT_TRUE(is_porcelain_chunk(hits->front())) << hits->front().chunk.text;
  EXPECT_EQ(hits->front().bm25_rank, 1);
  EXPECT_EQ(hits->front().vector_rank, 1);
  EXPECT_GT(hits->front().chunk.id, 0);
}

TEST_F(retrieval_test, HybridScoresAreReciprocalRankFusion) {
  retrieval_options opt;
  opt.k = 4;
  opt.candidates = 10;
  opt.rrf_k = 60;
  auto hits = hybrid_search(*store_, *emb_, "conductor metal reflection sphere", opt);
  ASSERT_TRUE(hits) << hits.error().message;
  ASSERT_EQ(hits->size(), 4u);
  for (std::size_t i = 0; i < hits->size(); ++i) {
    const hit& h = (*hits)[i];
    double expected = 0;
    if (h.bm25_rank) expected += 1.0 / (60 + *h.bm25_rank);
    if (h.vector_rank) expected += 1.0 / (60 + *h.vector_rank);
    EXPECT_DOUBLE_EQ(h.score, expected);
    EXPECT_TRUE(h.bm25_rank || h.vector_rank);
    EXPECT_EQ(h.bm25.has_value(), h.bm25_rank.has_value());
    EXPECT_EQ(h.cosine.has_value(), h.vector_rank.has_value());
    if (i) { EXPECT_GE((*hits)[i - 1].score, h.score); }
  }
  opt.k = 0;
  auto bad = hybrid_search(*store_, *emb_, "x", opt);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().kind, error_kind::invalid_argument);
}

TEST_F(retrieval_test, GreekSymbolsAreSearchable) {
  auto eps = store_->search_bm25("\xCE\xB5\xE2\x80\xB2 of marble", 3);  // "ε′ of marble"
  ASSERT_TRUE(eps) << eps.error().message;
  ASSERT_FALSE(eps->empty());
  EXPECT_NE(eps->front().chunk.text.find("marble"), std::string::npos);
  auto gamma = store_->search_bm25("\xCE\xB3", 3);  // lower-case γ finds "Γ ≈ −1"
  ASSERT_TRUE(gamma);
  ASSERT_EQ(gamma->size(), 1u);
  EXPECT_NE(gamma->front().chunk.heading_path.find("Metals"), std::string::npos);
  auto rho = hybrid_search(*store_, *emb_, "\xCF\x81\xE2\x82\x80 power reflectance");
  ASSERT_TRUE(rho);
  EXPECT_FALSE(rho->empty());
}

TEST_F(retrieval_test, UserQueriesCannotBreakMatchSyntax) {
  for (const std::string q : {"\"porcelain", "porcelain AND (glass OR", "NEAR(glass porcelain", "*", "-ptfe",
                              "heading_path:glass", "'; DROP TABLE chunks; --", "glass^2 + {x}", "a\"b\"c", "OR AND NOT"}) {
    auto b = store_->search_bm25(q, 5);
    ASSERT_TRUE(b) << q << ": " << b.error().message;
    auto h = hybrid_search(*store_, *emb_, q);
    ASSERT_TRUE(h) << q << ": " << h.error().message;
  }
  EXPECT_FALSE(store_->search_bm25("-ptfe", 5)->empty());
  EXPECT_GT(store_->chunk_count(), 0);  // still there
}

TEST_F(retrieval_test, EmptyAndStopWordQueries) {
  auto none = store_->search_bm25("??? ...", 5);
  ASSERT_TRUE(none);
  EXPECT_TRUE(none->empty());
  auto h = hybrid_search(*store_, *emb_, "??? ...");
  ASSERT_TRUE(h);
  EXPECT_TRUE(h->empty());
  auto stops = store_->search_bm25("of the at", 5);  // only stop words: still searched
  ASSERT_TRUE(stops);
  EXPECT_FALSE(stops->empty());
  auto k0 = store_->search_bm25("glass", 0);
  ASSERT_FALSE(k0);
  EXPECT_EQ(k0.error().kind, error_kind::invalid_argument);
}

TEST_F(retrieval_test, PlasticQueriesFindThePlasticsSection) {
  for (const std::string q : {"PTFE permittivity", "acrylic PMMA", "what is the permittivity of nylon"}) {
    auto hits = hybrid_search(*store_, *emb_, q);
    ASSERT_TRUE(hits);
    ASSERT_FALSE(hits->empty());
    EXPECT_NE(hits->front().chunk.heading_path.find("Plastics"), std::string::npos) << q;
  }
  auto cal = hybrid_search(*store_, *emb_, "how do I calibrate with a metal sphere");
  ASSERT_TRUE(cal);
  EXPECT_EQ(cal->front().chunk.document, "radar.md");
}

TEST(Retrieval, HitsCarryPdfPagesAndDocumentNames) {
  llmaterial::rag::testing::pdf_writer w;
  w.add_text_page({"1 Overview", "", "This handbook lists dielectric data."});
  w.add_text_page({"2 Stoneware", "", "Stoneware jugs have a permittivity near 6 at 60 GHz."});
  w.add_text_page({"3 Foam", "", "Expanded polystyrene foam is almost air: permittivity 1.03."});
  const std::string pdf = w.finish();
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  ASSERT_TRUE(s->add_document(bytes_of(pdf), "handbook.pdf", *emb));
  ASSERT_TRUE(s->add_document(bytes_of(std::string(k_radar)), "radar.md", *emb));
  auto hits = hybrid_search(*s, *emb, "stoneware jug");
  ASSERT_TRUE(hits);
  ASSERT_FALSE(hits->empty());
  EXPECT_EQ(hits->front().chunk.document, "handbook.pdf");
  EXPECT_EQ(hits->front().chunk.page_start, 2);
  EXPECT_EQ(hits->front().chunk.page_end, 2);
  auto foam = hybrid_search(*s, *emb, "polystyrene foam");
  ASSERT_TRUE(foam);
  EXPECT_EQ(foam->front().chunk.page_start, 3);
}

TEST(Retrieval, EmptyStoreGivesNoHits) {
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  auto hits = hybrid_search(*s, *emb, "porcelain");
  ASSERT_TRUE(hits) << hits.error().message;
  EXPECT_TRUE(hits->empty());
}

// ---- the fact index (store.hpp search_facts; hybrid_search with a reflection target) ---------

namespace {

double fresnel(double eps) { return (std::sqrt(eps) - 1) / (std::sqrt(eps) + 1); }

// A store where the text lists favour long generic chunks and only one short chunk states the
// measured material: many sections that share the query's vocabulary, and one sentence about ZTA.
knowledge_store crowded_store(embedder& emb) {
  auto s = knowledge_store::open(":memory:");
  EXPECT_TRUE(s) << s.error().message;
  chunk_options small;
  small.target_chars = 300;
  small.max_chars = 700;
  std::string generic = "# Strong reflection and high permittivity\n\n";
  for (int i = 0; i < 40; ++i)
    generic += "## Note " + std::to_string(i) + "\n\nA very high apparent permittivity and a strong reflection: the relative "
               "permittivity of a lossy sample near 60 GHz, solid body, box, Fresnel coefficient, dielectric, not a "
               "conductor. Relative permittivity " + std::to_string(30 + i) + ".\n\n";
  EXPECT_TRUE(s->add_document(bytes_of(generic), "generic.md", emb, true, small));
  EXPECT_TRUE(s->add_document(bytes_of(k_dielectrics), "dielectrics.md", emb, true, small));
  const std::string zta = "# ZTA\n\nZirconia-toughened alumina has a relative permittivity of about 14 (range 13 to 15).\n";
  EXPECT_TRUE(s->add_document(bytes_of(zta), "zta.md", emb, false, small));
  return std::move(*s);
}

const std::string k_strong_query =
    "relative permittivity 14.0 (12.5 to 15.6): very high apparent permittivity, strong reflection; Fresnel coefficient "
    "0.58; box 10.0 x 8.0 x 5.0 cm, solid body";

}  // namespace

TEST(FactIndex, RanksTheStatementThatFitsFirst) {
  auto emb = make_builtin_embedder();
  auto store = crowded_store(*emb);
  // ε 14 → Γ 0.578; σ 0.02. Only the ZTA sentence predicts that (alumina 9.8 → 0.516, water 0.70).
  auto hits = store.search_facts(reflection_target{fresnel(14.0), 0.02, 0.02}, 5);
  ASSERT_TRUE(hits) << hits.error().message;
  ASSERT_FALSE(hits->empty());
  EXPECT_EQ(hits->front().chunk.document, "zta.md");
  EXPECT_EQ(hits->front().fact_rank, 1);
  EXPECT_EQ(hits->front().fact_distance, 0.0);
  EXPECT_NE(hits->front().fact_material.find("lumina"), std::string::npos) << hits->front().fact_material;
  for (std::size_t i = 1; i < hits->size(); ++i) EXPECT_LE((*hits)[i].score, (*hits)[i - 1].score);
  // Alumina (9.8 → Γ 0.516) lies 3 σ below: outside the 2.5 σ tolerance, so not listed at all.
  for (const auto& h : *hits) EXPECT_EQ(h.fact_material.find("99.5"), std::string::npos) << h.fact_material;
  // A conductor target finds the metals sentence, not the dielectrics.
  auto metal = store.search_facts(reflection_target{1.0, 0.03, 0.03}, 3);
  ASSERT_TRUE(metal);
  ASSERT_FALSE(metal->empty());
  EXPECT_NE(metal->front().chunk.text.find("conductor"), std::string::npos) << metal->front().chunk.text;
}

TEST(FactIndex, AShortUploadReachesTheHitsOnlyThroughTheFactList) {
  auto emb = make_builtin_embedder();
  auto store = crowded_store(*emb);
  retrieval_options o;
  o.k = 6;
  auto text_only = hybrid_search(store, *emb, k_strong_query, o);
  ASSERT_TRUE(text_only) << text_only.error().message;
  auto in = [](const std::vector<hit>& hs) {
    return std::any_of(hs.begin(), hs.end(), [](const hit& h) { return h.chunk.document == "zta.md"; });
  };
  EXPECT_FALSE(in(*text_only)) << "the test needs text lists that miss the upload";
  auto with = hybrid_search(store, *emb, k_strong_query, reflection_target{fresnel(14.0), 0.02, 0.02}, o);
  ASSERT_TRUE(with) << with.error().message;
  EXPECT_EQ(with->size(), 6u);
  EXPECT_TRUE(in(*with));
  std::set<long long> ids;
  for (const auto& h : *with) EXPECT_TRUE(ids.insert(h.chunk.id).second) << "chunk " << h.chunk.id << " twice";
  // evidence = 0: the fact list only votes in the fusion, and one vote is not enough here.
  o.evidence = 0;
  auto vote_only = hybrid_search(store, *emb, k_strong_query, reflection_target{fresnel(14.0), 0.02, 0.02}, o);
  ASSERT_TRUE(vote_only);
  EXPECT_FALSE(in(*vote_only));
}

TEST(FactIndex, BadTargetsAreRefused) {
  auto emb = make_builtin_embedder();
  auto store = crowded_store(*emb);
  EXPECT_FALSE(store.search_facts(reflection_target{0.5, 0.0, 0.02}, 3));
  EXPECT_FALSE(store.search_facts(reflection_target{std::nan(""), 0.02, 0.02}, 3));
  EXPECT_FALSE(store.search_facts(reflection_target{0.5, 0.02, 0.02}, 0));
}

TEST(FactIndex, EvidenceSlotsGoToDistinctMaterials) {
  // Three documents repeating one material must not take every evidence slot from another
  // material that fits the measurement too.
  auto emb = make_builtin_embedder();
  auto store = crowded_store(*emb);
  chunk_options small;
  small.target_chars = 300;
  small.max_chars = 700;
  for (int i = 0; i < 2; ++i)
    ASSERT_TRUE(store.add_document(bytes_of("# ZTA " + std::to_string(i) + "\n\nZirconia-toughened alumina has a relative "
                                            "permittivity of about 14 (range 13 to 15), batch " + std::to_string(i) + ".\n"),
                                   "zta" + std::to_string(i) + ".md", *emb, false, small));
  ASSERT_TRUE(store.add_document(bytes_of("# Q\n\nQuartzite has a relative permittivity of about 15.5.\n"), "quartzite.md", *emb,
                                 false, small));
  const reflection_target t{fresnel(14.0), 0.02, 0.02};
  auto facts = store.search_facts(t, 10);
  ASSERT_TRUE(facts);
  ASSERT_GE(facts->size(), 4u);
  for (int i = 0; i < 3; ++i) EXPECT_NE((*facts)[std::size_t(i)].fact_material.find("lumina"), std::string::npos) << i;
  retrieval_options o;
  o.k = 6;
  o.evidence = 2;
  auto hits = hybrid_search(store, *emb, k_strong_query, t, o);
  ASSERT_TRUE(hits) << hits.error().message;
  bool quartzite = false;
  for (const auto& h : *hits) quartzite |= h.chunk.document == "quartzite.md";
  EXPECT_TRUE(quartzite);
}
