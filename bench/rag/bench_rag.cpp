// Knowledge-base benchmarks (docs/performance.md, "Knowledge base"):
//   BM_IngestPdf      a 240-page text PDF made with the tests' pdf_writer → parse (poppler) + chunk +
//                     builtin embed + SQLite (file, WAL, one transaction); reports pages/s
//   BM_ParsePdf, BM_ChunkPdf, BM_EmbedChunks   the same work stage by stage
//   BM_HybridQuery50k a 50,000-chunk store (built once in a temp file) queried with 2,000 varied
//                     queries; reports p50/p95/p99 latency of hybrid_search (BM25 + cosine + RRF)
//   BM_Bm25Query50k, BM_VectorQuery50k         the two halves alone
//   BM_FactQuery50k, BM_HybridFactQuery50k     the fact-index list alone, and hybrid_search with a
//                     measured reflection (BM25 + cosine + facts + RRF + evidence slots)
//   BM_BuiltinIdentify the built-in reasoner on hits retrieved (outside the timing) from a store of
//                     the shipped kb_docs, for measurements across the regimes; goal < 20 ms
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/rag/store.hpp"
#include "pdf_writer.hpp"

using namespace llmaterial::rag;
namespace fs = std::filesystem;

namespace {

std::span<const std::byte> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

const std::vector<std::string>& materials() {
  static const std::vector<std::string> m = {
      "porcelain", "stoneware", "soda-lime glass", "borosilicate glass", "fused silica", "alumina", "marble",
      "PTFE", "HDPE", "polypropylene", "polystyrene", "polycarbonate", "PVC", "ABS", "PMMA", "nylon", "PET", "PLA",
      "POM", "dry wood", "plywood", "chipboard", "cardboard", "paper", "neoprene", "silicone rubber", "concrete",
      "brick", "plasterboard", "water", "ice", "human skin", "fat", "polystyrene foam", "mineral oil",
      "aluminium", "copper", "stainless steel", "granite", "sandstone", "quartz", "sapphire", "zirconia", "epoxy",
      "FR-4", "polyimide", "leather", "cotton", "wool", "sugar", "salt", "flour"};
  return m;
}

// Pseudo-words for filler text (a 6,000-word vocabulary sampled with a Zipf-like law).
class text_source {
 public:
  explicit text_source(unsigned seed) : rng_(seed) {
    static const char* syll[] = {"ka", "re", "mi", "to", "lu", "san", "dor", "vel", "qui", "ne", "pha", "stro",
                                 "gen", "tal", "mon", "ri", "ce", "bar", "ul", "om", "tri", "ze", "pol", "fin"};
    std::mt19937 g(42);
    while (vocab_.size() < 6000) {
      std::string w;
      const int n = 2 + int(g() % 3);
      for (int i = 0; i < n; ++i) w += syll[g() % 24];
      vocab_.push_back(w);
    }
    for (std::size_t i = 0; i < vocab_.size(); ++i) cdf_.push_back((cdf_.empty() ? 0 : cdf_.back()) + 1.0 / double(i + 1));
  }
  const std::string& word() {
    const double u = std::uniform_real_distribution<double>(0, cdf_.back())(rng_);
    return vocab_[std::size_t(std::lower_bound(cdf_.begin(), cdf_.end(), u) - cdf_.begin())];
  }
  const std::string& material() { return materials()[rng_() % materials().size()]; }
  std::string sentence() {
    std::string s;
    switch (rng_() % 3) {
      case 0:
        s = "The relative permittivity of " + material() + " at 60 GHz is about " + std::to_string(2 + rng_() % 9) + "." +
            std::to_string(rng_() % 10);
        break;
      case 1: s = "Measured samples of " + material() + " show"; break;
      default: s = "In practice"; break;
    }
    const int n = 6 + int(rng_() % 10);
    for (int i = 0; i < n; ++i) s += " " + word();
    return s + ".";
  }
  std::mt19937& rng() { return rng_; }

 private:
  std::mt19937 rng_;
  std::vector<std::string> vocab_;
  std::vector<double> cdf_;
};

// A text PDF of `pages` pages: a numbered heading every 4 pages, ~45 lines of prose per page.
std::string make_pdf(int pages) {
  text_source src(7);
  llmaterial::rag::testing::pdf_writer w;
  for (int p = 0; p < pages; ++p) {
    std::vector<std::string> lines;
    if (p % 4 == 0) {
      lines.push_back(std::to_string(p / 4 + 1) + " Section about " + src.material());
      lines.push_back("");
    }
    while (lines.size() < 44) {
      std::string para;
      for (int s = 0; s < 4; ++s) para += src.sentence() + " ";
      for (auto& l : llmaterial::rag::testing::pdf_writer::wrap(para, 85)) lines.push_back(std::move(l));
      lines.push_back("");
    }
    w.add_text_page(lines);
  }
  return w.finish("Benchmark handbook");
}

const std::string& pdf240() {
  static const std::string pdf = make_pdf(240);
  return pdf;
}
constexpr int k_pages = 240;

std::string temp_path(const std::string& stem) {
  return (fs::temp_directory_path() / (stem + "-" + std::to_string(::getpid()) + ".sqlite")).string();
}
void remove_store(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(path + suffix);
}

void BM_IngestPdf(benchmark::State& state) {
  const std::string& pdf = pdf240();
  auto emb = make_builtin_embedder();
  const std::string path = temp_path("llmaterial-bench-ingest");
  std::size_t chunks = 0;
  for (auto _ : state) {
    state.PauseTiming();
    remove_store(path);
    auto store = knowledge_store::open(path);
    if (!store) state.SkipWithError(store.error().message.c_str());
    state.ResumeTiming();
    auto r = store->add_document(bytes_of(pdf), "handbook.pdf", *emb);
    if (!r) {
      state.SkipWithError(r.error().message.c_str());
      break;
    }
    chunks = std::size_t(r->document.chunks);
  }
  remove_store(path);
  state.counters["pages_per_s"] = benchmark::Counter(k_pages, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["pages"] = k_pages;
  state.counters["chunks"] = double(chunks);
  state.counters["MB"] = double(pdf.size()) / 1e6;
}
BENCHMARK(BM_IngestPdf)->Unit(benchmark::kMillisecond)->MinTime(2.0)->UseRealTime();

void BM_ParsePdf(benchmark::State& state) {
  const std::string& pdf = pdf240();
  for (auto _ : state) {
    auto d = parse_document(bytes_of(pdf), "handbook.pdf");
    benchmark::DoNotOptimize(d);
  }
  state.counters["pages_per_s"] = benchmark::Counter(k_pages, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_ParsePdf)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ChunkPdf(benchmark::State& state) {
  const auto doc = *parse_document(bytes_of(pdf240()), "handbook.pdf");
  for (auto _ : state) {
    auto c = chunk_document(doc);
    benchmark::DoNotOptimize(c);
  }
  state.counters["pages_per_s"] = benchmark::Counter(k_pages, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_ChunkPdf)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_EmbedChunks(benchmark::State& state) {
  const auto chunks = chunk_document(*parse_document(bytes_of(pdf240()), "handbook.pdf"));
  std::vector<std::string> texts;
  std::size_t chars = 0;
  for (const auto& c : chunks) {
    texts.push_back(c.text);
    chars += c.text.size();
  }
  auto emb = make_builtin_embedder();
  for (auto _ : state) {
    auto v = emb->embed(texts);
    benchmark::DoNotOptimize(v);
  }
  state.counters["pages_per_s"] = benchmark::Counter(k_pages, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["chunks_per_s"] = benchmark::Counter(double(texts.size()), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["chars_per_chunk"] = double(chars) / double(texts.size());
}
BENCHMARK(BM_EmbedChunks)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- 50k-chunk store -------------------------------------------------------------------------------

constexpr int k_target_chunks = 50000;

// LLMATERIAL_RAG_BENCH_STORE=<file> keeps the 50k store there and reuses it on the next run.
const char* kept_store() { return std::getenv("LLMATERIAL_RAG_BENCH_STORE"); }

struct big_store {
  std::string path = kept_store() ? kept_store() : temp_path("llmaterial-bench-50k");
  std::unique_ptr<knowledge_store> store;
  std::unique_ptr<embedder> emb = make_builtin_embedder();
  std::vector<std::string> queries;
  double build_s = 0;
  big_store() {
    const bool reuse = kept_store() && fs::exists(path);
    if (!reuse) remove_store(path);
    auto s = knowledge_store::open(path);
    if (!s) {
      std::fprintf(stderr, "%s\n", s.error().message.c_str());
      std::abort();
    }
    store = std::make_unique<knowledge_store>(std::move(*s));
    text_source src(11);
    const auto t0 = std::chrono::steady_clock::now();
    // 500 Markdown documents × 100 sections of 4–7 sentences (one chunk each, ~600–900 chars)
    for (int d = 0; !reuse && store->chunk_count() < k_target_chunks; ++d) {
      std::string md = "# Document " + std::to_string(d) + " on " + src.material() + "\n\n";
      for (int sec = 0; sec < 100; ++sec) {
        md += "## " + src.material() + " part " + std::to_string(sec) + "\n\n";
        const int n = 4 + int(src.rng()() % 4);
        for (int i = 0; i < n; ++i) md += src.sentence() + " ";
        md += "\n\n";
      }
      auto r = store->add_document(bytes_of(md), "doc" + std::to_string(d) + ".md", *emb);
      if (!r) {
        std::fprintf(stderr, "%s\n", r.error().message.c_str());
        std::abort();
      }
    }
    build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    text_source qsrc(99);
    for (int i = 0; i < 2000; ++i) {
      switch (i % 4) {
        case 0: queries.push_back("permittivity of " + qsrc.material() + " at 60 GHz"); break;
        case 1: queries.push_back(qsrc.material() + " " + qsrc.word() + " " + qsrc.word()); break;
        case 2: queries.push_back("relative permittivity 5.6 (4.9-6.4) at 60 GHz; Fresnel reflection coefficient 0.41; "
                                  "dielectric, not a conductor; which materials have permittivity near 5.6");
                break;
        default: queries.push_back(qsrc.word() + " " + qsrc.word() + " " + qsrc.word() + " " + qsrc.word()); break;
      }
    }
  }
  ~big_store() {
    store.reset();
    if (!kept_store()) remove_store(path);
  }
};

big_store& big() {
  static big_store b;
  return b;
}

double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) * 1e3 + double(ts.tv_nsec) / 1e6;
}

template <class F>
void latency_benchmark(benchmark::State& state, F&& query) {
  big_store& b = big();
  const auto t0 = std::chrono::steady_clock::now();
  query(b.queries.front());  // loads the vector cache
  const double warm_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  // wall-clock and this thread's CPU time per query (the CPU figures stay meaningful on a shared machine)
  std::vector<double> ms, cpu_ms;
  std::size_t i = 0;
  for (auto _ : state) {
    const double c0 = thread_cpu_ms();
    const auto a = std::chrono::steady_clock::now();
    query(b.queries[i++ % b.queries.size()]);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count());
    cpu_ms.push_back(thread_cpu_ms() - c0);
  }
  std::sort(ms.begin(), ms.end());
  std::sort(cpu_ms.begin(), cpu_ms.end());
  auto pct = [](const std::vector<double>& v, double p) {
    return v.empty() ? 0.0 : v[std::min(v.size() - 1, std::size_t(p * double(v.size())))];
  };
  state.counters["p50_ms"] = pct(ms, 0.50);
  state.counters["p95_ms"] = pct(ms, 0.95);
  state.counters["p99_ms"] = pct(ms, 0.99);
  state.counters["p50_cpu_ms"] = pct(cpu_ms, 0.50);
  state.counters["p95_cpu_ms"] = pct(cpu_ms, 0.95);
  state.counters["chunks"] = double(b.store->chunk_count());
  state.counters["first_query_ms"] = warm_ms;
  state.counters["build_s"] = b.build_s;
}

void BM_HybridQuery50k(benchmark::State& state) {
  latency_benchmark(state, [](const std::string& q) {
    auto r = hybrid_search(*big().store, *big().emb, q);
    if (!r || r->empty()) std::abort();
    benchmark::DoNotOptimize(r);
  });
}
BENCHMARK(BM_HybridQuery50k)->Unit(benchmark::kMillisecond)->Iterations(2000);

void BM_Bm25Query50k(benchmark::State& state) {
  latency_benchmark(state, [](const std::string& q) {
    auto r = big().store->search_bm25(q, 30);
    benchmark::DoNotOptimize(r);
  });
}
BENCHMARK(BM_Bm25Query50k)->Unit(benchmark::kMillisecond)->Iterations(2000);

void BM_VectorQuery50k(benchmark::State& state) {
  latency_benchmark(state, [](const std::string& q) {
    auto v = big().emb->embed(std::span<const std::string>(&q, 1));
    auto r = big().store->search_vector(v->front(), 30);
    benchmark::DoNotOptimize(r);
  });
}
BENCHMARK(BM_VectorQuery50k)->Unit(benchmark::kMillisecond)->Iterations(2000);

// Measured reflections that cycle over the regimes (plastic, glass, water-like, conductor).
reflection_target target_for(std::size_t i) {
  static const double g[] = {0.22, 0.41, 0.65, 1.0};
  const double v = g[i % 4];
  return reflection_target{v, 0.03 * v + 0.01, 0.03 * v + 0.01};
}

void BM_FactQuery50k(benchmark::State& state) {
  std::size_t i = 0;
  latency_benchmark(state, [&](const std::string&) {
    auto r = big().store->search_facts(target_for(i++), 30);
    if (!r) std::abort();
    benchmark::DoNotOptimize(r);
  });
}
BENCHMARK(BM_FactQuery50k)->Unit(benchmark::kMillisecond)->Iterations(2000);

void BM_HybridFactQuery50k(benchmark::State& state) {
  std::size_t i = 0;
  latency_benchmark(state, [&](const std::string& q) {
    auto r = hybrid_search(*big().store, *big().emb, q, target_for(i++));
    if (!r || r->empty()) std::abort();
    benchmark::DoNotOptimize(r);
  });
}
BENCHMARK(BM_HybridFactQuery50k)->Unit(benchmark::kMillisecond)->Iterations(2000);

// ---- the built-in reasoner after retrieval ------------------------------------------------------

measurement measured(double gamma, double rel_sigma, const char* shape, nlohmann::json geometry) {
  measurement m;
  auto eps = [](double g) { return std::pow((1 + g) / (1 - g), 2); };
  const double lo = gamma * (1 - rel_sigma), hi = std::min(0.999, gamma * (1 + rel_sigma));
  m.fresnel_coefficient = measured_value{gamma, lo, hi};
  if (gamma < 0.85) m.relative_permittivity = measured_value{eps(gamma), eps(lo), eps(hi)};
  else m.conductor_like = true;
  m.rcs_m2 = measured_value{0.02, 0.019, 0.021};
  m.snr_db = measured_value{60, 59.9, 60.1};
  m.range_m = measured_value{0.9, 0.899, 0.901};
  m.normalization = "geometry";
  m.calibrated = true;
  m.near_field = true;
  if (!geometry.contains("shape")) geometry["shape"] = shape;
  m.geometry = geometry_hint_from_json(geometry);
  return m;
}

struct reasoner_case {
  measurement m;
  std::vector<hit> hits;
};

std::vector<reasoner_case>& reasoner_cases(int k) {
  static std::map<int, std::vector<reasoner_case>> by_k;
  auto& cases = by_k[k];
  if (!cases.empty()) return cases;
  static std::unique_ptr<embedder> emb = make_builtin_embedder();
  static std::unique_ptr<knowledge_store> store = [] {
    auto s = knowledge_store::open(":memory:");
    if (!s) std::abort();
    auto st = std::make_unique<knowledge_store>(std::move(*s));
    for (const auto& e : fs::directory_iterator(fs::path(LLMATERIAL_SOURCE_DIR) / "kb_docs")) {
      if (e.path().extension() != ".md") continue;
      std::ifstream f(e.path(), std::ios::binary);
      std::stringstream ss;
      ss << f.rdbuf();
      const std::string text = ss.str();
      if (!st->add_document(bytes_of(text), e.path().filename().string(), *emb, true)) std::abort();
    }
    return st;
  }();
  const nlohmann::json cup = {{"shape", "cylinder"}, {"radius_m", 0.04}, {"height_m", 0.10}};
  const nlohmann::json bottle = {{"shape", "cylinder"}, {"radius_m", 0.035}, {"height_m", 0.22}, {"hollow", true}};
  const nlohmann::json block = {{"shape", "box"}, {"width_m", 0.1}, {"height_m", 0.08}, {"depth_m", 0.05}};
  for (auto m : {measured(0.25, 0.06, "cylinder", bottle), measured(0.41, 0.06, "box", block),
                 measured(0.65, 0.06, "cylinder", cup), measured(0.69, 0.05, "box", block),
                 measured(0.99, 0.05, "cylinder", cup)}) {
    retrieval_options o;
    o.k = k;
    auto hits = hybrid_search(*store, *emb, build_query(m), reflection_target_of(m), o);
    if (!hits) std::abort();
    cases.push_back({std::move(m), std::move(*hits)});
  }
  return cases;
}

void BM_BuiltinIdentify(benchmark::State& state) {
  auto& cases = reasoner_cases(int(state.range(0)));
  std::vector<double> ms;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& c = cases[i++ % cases.size()];
    const auto a = std::chrono::steady_clock::now();
    auto id = builtin_identify(c.m, c.hits, true);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count());
    benchmark::DoNotOptimize(id);
  }
  std::sort(ms.begin(), ms.end());
  state.counters["p50_ms"] = ms[ms.size() / 2];
  state.counters["p95_ms"] = ms[std::min(ms.size() - 1, std::size_t(0.95 * double(ms.size())))];
  state.counters["max_ms"] = ms.back();
  state.counters["hits"] = double(cases.front().hits.size());
}
BENCHMARK(BM_BuiltinIdentify)->Arg(6)->Arg(12)->Arg(24)->Unit(benchmark::kMillisecond)->Iterations(500);

}  // namespace

BENCHMARK_MAIN();
