// metrics_registry: exact exposition text, histogram buckets, escaping, number formats, the
// label-set cap, callback gauges, concurrency, and the programming-error paths (asserts in debug
// builds, detached families and dummy children in release builds).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "llmaterial/daemon/metrics.hpp"

using namespace llmaterial::daemon;

namespace {

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// The value text of the sample line "<series> <value>", or "<absent>".
std::string sample(const std::string& text, const std::string& series) {
  for (const std::string& line : lines_of(text)) {
    if (line.size() > series.size() && line.starts_with(series) && line[series.size()] == ' ') {
      return line.substr(series.size() + 1);
    }
  }
  return "<absent>";
}

std::size_t count_samples(const std::string& text, const std::string& name) {
  std::size_t n = 0;
  for (const std::string& line : lines_of(text)) {
    if (line.starts_with(name + "{") || line.starts_with(name + " ")) ++n;
  }
  return n;
}

}  // namespace

TEST(Metrics, RendersSmallRegistryExactly) {
  metrics_registry r;
  // Registered out of name order: render sorts families by name and children by label values.
  auto& clients = r.gauge("llmaterial_ws_clients", "Connected WebSocket clients");
  auto& latency = r.histogram("llmaterial_identify_latency_ms", "Identify latency", {1, 10}, {"stage"});
  auto& requests =
      r.counter("llmaterial_http_requests_total", "HTTP requests by route and status", {"route", "status"});
  r.gauge_callback("llmaterial_kb_documents", "Documents in the knowledge base", [] { return 12.0; });

  requests.with({"/identify", "200"}).inc();
  requests.with({"/identify", "200"}).inc(2);
  requests.with({"/health", "500"}).inc();
  clients.with({}).inc(3);
  clients.with({}).dec();
  auto& dsp = latency.with({"dsp"});
  dsp.observe(0.5);
  dsp.observe(10);
  dsp.observe(11.5);

  EXPECT_EQ(r.render(),
            "# HELP llmaterial_http_requests_total HTTP requests by route and status\n"
            "# TYPE llmaterial_http_requests_total counter\n"
            "llmaterial_http_requests_total{route=\"/health\",status=\"500\"} 1\n"
            "llmaterial_http_requests_total{route=\"/identify\",status=\"200\"} 3\n"
            "# HELP llmaterial_identify_latency_ms Identify latency\n"
            "# TYPE llmaterial_identify_latency_ms histogram\n"
            "llmaterial_identify_latency_ms_bucket{stage=\"dsp\",le=\"1\"} 1\n"
            "llmaterial_identify_latency_ms_bucket{stage=\"dsp\",le=\"10\"} 2\n"
            "llmaterial_identify_latency_ms_bucket{stage=\"dsp\",le=\"+Inf\"} 3\n"
            "llmaterial_identify_latency_ms_sum{stage=\"dsp\"} 22\n"
            "llmaterial_identify_latency_ms_count{stage=\"dsp\"} 3\n"
            "# HELP llmaterial_kb_documents Documents in the knowledge base\n"
            "# TYPE llmaterial_kb_documents gauge\n"
            "llmaterial_kb_documents 12\n"
            "# HELP llmaterial_ws_clients Connected WebSocket clients\n"
            "# TYPE llmaterial_ws_clients gauge\n"
            "llmaterial_ws_clients 2\n");
}

TEST(Metrics, EmptyRegistryRendersNothing) { EXPECT_EQ(metrics_registry{}.render(), ""); }

TEST(Metrics, UnlabelledFamilyRendersZeroBeforeUseLabelledOneOnlyHeaders) {
  metrics_registry r;
  r.counter("a_total", "plain");
  r.counter("b_total", "labelled", {"route"});
  r.histogram("c_ms", "plain histogram", {5});
  EXPECT_EQ(r.render(),
            "# HELP a_total plain\n# TYPE a_total counter\na_total 0\n"
            "# HELP b_total labelled\n# TYPE b_total counter\n"
            "# HELP c_ms plain histogram\n# TYPE c_ms histogram\n"
            "c_ms_bucket{le=\"5\"} 0\nc_ms_bucket{le=\"+Inf\"} 0\nc_ms_sum 0\nc_ms_count 0\n");
}

TEST(Metrics, HistogramBucketsAreCumulativeWithInclusiveBoundsAndInf) {
  metrics_registry r;
  auto& h = r.histogram("h_ms", "h", {1, 2, 5}).with({});
  for (double v : {-3.0, 0.0, 1.0, 1.5, 2.0, 4.5, 5.0, 100.0}) h.observe(v);
  h.observe(std::numeric_limits<double>::quiet_NaN());  // ignored

  EXPECT_EQ(h.bucket_count(0), 3u);  // -3, 0, 1 (le is inclusive)
  EXPECT_EQ(h.bucket_count(1), 2u);  // 1.5, 2
  EXPECT_EQ(h.bucket_count(2), 2u);  // 4.5, 5
  EXPECT_EQ(h.bucket_count(3), 1u);  // 100 → +Inf only
  EXPECT_EQ(h.count(), 8u);
  EXPECT_EQ(h.sum(), 111);

  const std::string text = r.render();
  EXPECT_EQ(sample(text, "h_ms_bucket{le=\"1\"}"), "3");
  EXPECT_EQ(sample(text, "h_ms_bucket{le=\"2\"}"), "5");
  EXPECT_EQ(sample(text, "h_ms_bucket{le=\"5\"}"), "7");
  EXPECT_EQ(sample(text, "h_ms_bucket{le=\"+Inf\"}"), "8");
  EXPECT_EQ(sample(text, "h_ms_count"), "8");
  EXPECT_EQ(sample(text, "h_ms_sum"), "111");
}

TEST(Metrics, HistogramAcceptsTrailingInfAndDefaultLatencyBuckets) {
  metrics_registry r;
  auto& a = r.histogram("a_ms", "a", {1, 2, std::numeric_limits<double>::infinity()});
  EXPECT_EQ(&a, &r.histogram("a_ms", "a", {1, 2}));  // the +Inf was dropped, so it is the same family
  a.with({}).observe(1.5);
  EXPECT_EQ(count_samples(r.render(), "a_ms_bucket"), 3u);  // le=1, le=2, le=+Inf — no second +Inf

  const std::vector<double> b = default_latency_buckets_ms();
  ASSERT_FALSE(b.empty());
  EXPECT_EQ(b.front(), 0.5);
  EXPECT_EQ(b.back(), 30000);
  EXPECT_TRUE(std::is_sorted(b.begin(), b.end()));
  auto& lat = r.histogram("lat_ms", "latency", b, {"route"});
  lat.with({"/x"}).observe(3);
  const std::string text = r.render();
  EXPECT_EQ(sample(text, "lat_ms_bucket{route=\"/x\",le=\"2.5\"}"), "0");
  EXPECT_EQ(sample(text, "lat_ms_bucket{route=\"/x\",le=\"5\"}"), "1");
  EXPECT_EQ(sample(text, "lat_ms_bucket{route=\"/x\",le=\"30000\"}"), "1");
  EXPECT_EQ(count_samples(text, "lat_ms_bucket"), b.size() + 1);
}

TEST(Metrics, EscapesLabelValuesAndHelp) {
  metrics_registry r;
  auto& c = r.counter("esc_total", "back\\slash \"quoted\"\nsecond line", {"v"});
  c.with({"a\\b\"c\nd"}).inc();
  EXPECT_EQ(r.render(),
            "# HELP esc_total back\\\\slash \"quoted\"\\nsecond line\n"
            "# TYPE esc_total counter\n"
            "esc_total{v=\"a\\\\b\\\"c\\nd\"} 1\n");
}

TEST(Metrics, SanitisesInvalidUtf8AndCutsLongLabelValues) {
  metrics_registry r;
  auto& c = r.counter("u_total", "u", {"v"});
  c.with({"ok\xFF"}).inc();
  c.with({"\xC3\xA9t\xC3\xA9"}).inc();  // valid "été" stays as it is
  const std::string text = r.render();
  EXPECT_EQ(sample(text, "u_total{v=\"ok\xEF\xBF\xBD\"}"), "1");
  EXPECT_EQ(sample(text, "u_total{v=\"\xC3\xA9t\xC3\xA9\"}"), "1");

  // Values differing only past the cut share a child; the cut never splits a code point.
  const std::string long_value = std::string(max_label_value_bytes - 1, 'x') + "\xC3\xA9" + "tail";
  counter& a = c.with({long_value});
  counter& b = c.with({long_value + "more"});
  EXPECT_EQ(&a, &b);
  EXPECT_EQ(sample(r.render(), "u_total{v=\"" + std::string(max_label_value_bytes - 1, 'x') + "\"}"), "0");
}

TEST(Metrics, FormatsNumbersAsPrometheusDoes) {
  metrics_registry r;
  auto& g = r.gauge("g", "g", {"case"});
  const std::vector<std::pair<double, std::string>> cases = {
      {0, "0"},
      {-3, "-3"},
      {2.5, "2.5"},
      {0.1, "0.1"},
      {123456789012345, "123456789012345"},
      {1e20, "1e+20"},
      {-1.5e-7, "-1.5e-07"},
      {std::numeric_limits<double>::infinity(), "+Inf"},
      {-std::numeric_limits<double>::infinity(), "-Inf"},
      {std::numeric_limits<double>::quiet_NaN(), "NaN"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) g.with({std::to_string(i)}).set(cases[i].first);
  const std::string text = r.render();
  for (std::size_t i = 0; i < cases.size(); ++i) {
    EXPECT_EQ(sample(text, "g{case=\"" + std::to_string(i) + "\"}"), cases[i].second) << "case " << i;
  }
}

TEST(Metrics, SameNameReturnsSameFamilyAndChildrenAreStable) {
  metrics_registry r;
  auto& a = r.counter("x_total", "first help", {"k"});
  auto& b = r.counter("x_total", "other help", {"k"});
  EXPECT_EQ(&a, &b);
  counter& c1 = a.with({"v"});
  for (int i = 0; i < 100; ++i) a.with({"v" + std::to_string(i)});  // map grows around it
  EXPECT_EQ(&c1, &b.with({"v"}));
  EXPECT_NE(r.render().find("# HELP x_total first help\n"), std::string::npos);
  EXPECT_EQ(a.name(), "x_total");
  EXPECT_EQ(a.label_names(), std::vector<std::string>{"k"});
}

TEST(Metrics, CapsLabelSetsWithOverflowChild) {
  metrics_registry r;
  auto& c = r.counter("req_total", "requests", {"route", "status"});
  for (std::size_t i = 0; i < max_label_sets; ++i) c.with({"/r" + std::to_string(i), "200"}).inc();
  EXPECT_EQ(c.size(), max_label_sets);

  for (int i = 0; i < 50; ++i) c.with({"/hostile" + std::to_string(i), "404"}).inc();
  EXPECT_EQ(c.size(), max_label_sets + 1);  // the one overflow child, nothing more
  c.with({"/r7", "200"}).inc();             // existing combinations keep their own child

  const std::string text = r.render();
  EXPECT_EQ(count_samples(text, "req_total"), max_label_sets + 1);
  EXPECT_EQ(sample(text, "req_total{route=\"other\",status=\"other\"}"), "50");
  EXPECT_EQ(sample(text, "req_total{route=\"/r7\",status=\"200\"}"), "2");
  EXPECT_EQ(sample(text, "req_total{route=\"/hostile0\",status=\"404\"}"), "<absent>");
  EXPECT_EQ(&c.with({"other", "other"}), &c.with({"/yet-another", "500"}));
}

TEST(Metrics, CallbackGaugeIsComputedAtRenderReplacedAndRemoved) {
  metrics_registry r;
  std::atomic<int> documents{3};
  r.gauge_callback("kb_documents", "documents", [&] { return static_cast<double>(documents.load()); });
  EXPECT_EQ(sample(r.render(), "kb_documents"), "3");
  documents = 12;
  EXPECT_EQ(sample(r.render(), "kb_documents"), "12");

  r.gauge_callback("kb_documents", "documents, again", [] { return 0.25; });
  std::string text = r.render();
  EXPECT_EQ(sample(text, "kb_documents"), "0.25");
  EXPECT_NE(text.find("# HELP kb_documents documents, again\n"), std::string::npos);

  r.remove_gauge_callback("kb_documents");
  r.remove_gauge_callback("never_registered");
  EXPECT_EQ(r.render(), "");
}

TEST(Metrics, ThrowingCallbackLosesOnlyItsSample) {
  metrics_registry r;
  r.gauge_callback("bad", "throws", []() -> double { throw std::runtime_error("db gone"); });
  r.gauge("good", "fine").with({}).set(1);
  EXPECT_EQ(r.render(), "# HELP bad throws\n# TYPE bad gauge\n# HELP good fine\n# TYPE good gauge\ngood 1\n");
}

TEST(Metrics, CallbackMayUseTheRegistry) {
  metrics_registry r;
  r.gauge_callback("cb", "cb", [&r] {
    r.counter("renders_total", "renders").with({}).inc();  // would deadlock if render held the registry mutex
    return 1.0;
  });
  r.render();  // registers renders_total from inside render
  // The second render runs the callback ("cb" sorts first), then renders the counter.
  EXPECT_EQ(sample(r.render(), "renders_total"), "2");
}

TEST(Metrics, RemoveWaitsForRunningCallback) {
  metrics_registry r;
  std::atomic<bool> entered{false}, finished{false};
  r.gauge_callback("slow", "slow", [&] {
    entered = true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    finished = true;
    return 1.0;
  });
  std::thread renderer([&] { r.render(); });
  while (!entered) std::this_thread::yield();
  r.remove_gauge_callback("slow");
  EXPECT_TRUE(finished);  // after remove returns, what the callback refers to may be destroyed
  renderer.join();
}

TEST(Metrics, ConcurrentUpdatesAreExact) {
  metrics_registry r;
  auto& hits = r.counter("hits_total", "hits", {"route"});
  auto& level = r.gauge("level", "level");
  auto& lat = r.histogram("lat_ms", "lat", {0.5, 2});
  constexpr int threads = 4, per_thread = 100'000;
  std::atomic<bool> done{false};
  std::thread renderer([&] {
    while (!done) r.render();  // renders race with updates and child creation
  });
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t) {
    workers.emplace_back([&, t] {
      counter& cached = hits.with({"/identify"});
      for (int i = 0; i < per_thread; ++i) {
        if (i % 2 == 0) {
          cached.inc();
        } else {
          hits.with({"/identify"}).inc();
        }
        if (i % 1000 == 0) hits.with({"/t" + std::to_string(t) + "/" + std::to_string(i / 1000 % 20)}).inc();
        level.with({}).inc();
        level.with({}).dec();
        lat.with({}).observe(1);
      }
    });
  }
  for (auto& w : workers) w.join();
  done = true;
  renderer.join();

  EXPECT_EQ(hits.with({"/identify"}).value(), threads * per_thread);
  EXPECT_EQ(hits.size(), 1u + threads * 20);
  EXPECT_EQ(level.with({}).value(), 0);
  EXPECT_EQ(lat.with({}).count(), static_cast<std::uint64_t>(threads * per_thread));
  EXPECT_EQ(lat.with({}).sum(), threads * per_thread);
  const std::string text = r.render();
  EXPECT_EQ(sample(text, "hits_total{route=\"/identify\"}"), "400000");
  EXPECT_EQ(sample(text, "lat_ms_bucket{le=\"2\"}"), "400000");
  EXPECT_EQ(sample(text, "lat_ms_bucket{le=\"0.5\"}"), "0");
}

// Programming errors: asserts in debug builds; in release builds (-DNDEBUG) the documented
// fallbacks, which EXPECT_DEBUG_DEATH lets run and the #ifdef blocks check.

TEST(MetricsDeathTest, ConflictingRegistrationAsserts) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  metrics_registry r;
  auto& c = r.counter("dup", "c", {"a"});
  c.with({"1"}).inc();
  gauge_family* as_gauge = nullptr;
  counter_family* other_labels = nullptr;
  EXPECT_DEBUG_DEATH(as_gauge = &r.gauge("dup", "g", {"a"}), "another type");
  EXPECT_DEBUG_DEATH(other_labels = &r.counter("dup", "c", {"b"}), "another type");
  EXPECT_DEBUG_DEATH(r.histogram("dup_h", "h", {2, 1}), "invalid");
  EXPECT_DEBUG_DEATH(r.histogram("dup_h", "h", {1}, {"le"}), "invalid");
  EXPECT_DEBUG_DEATH(r.counter("9starts_with_digit", "c"), "invalid");
  EXPECT_DEBUG_DEATH(r.counter("ok", "c", {"__reserved"}), "invalid");
  EXPECT_DEBUG_DEATH(r.counter("ok", "c", {"a", "a"}), "invalid");
  EXPECT_DEBUG_DEATH(r.gauge_callback("dup", "cb", [] { return 1.0; }), "name taken");
#ifdef NDEBUG
  ASSERT_NE(as_gauge, nullptr);
  as_gauge->with({"1"}).set(99);
  other_labels->with({"x"}).inc();
  EXPECT_NE(static_cast<void*>(other_labels), static_cast<void*>(&c));
  EXPECT_EQ(other_labels, &r.counter("dup", "c", {"b"}));  // reused, not one more per call
  EXPECT_EQ(r.render(), "# HELP dup c\n# TYPE dup counter\ndup{a=\"1\"} 1\n");
#else
  (void)as_gauge;
  (void)other_labels;
#endif
}

TEST(MetricsDeathTest, WrongLabelCountAssertsAndNeverRenders) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  metrics_registry r;
  auto& c = r.counter("req_total", "r", {"route", "status"});
  counter* dummy = nullptr;
  EXPECT_DEBUG_DEATH(dummy = &c.with({"/only-route"}), "one value per label");
  EXPECT_DEBUG_DEATH(r.histogram("h_ms", "h", {1}, {"a"}).with({}), "one value per label");
#ifdef NDEBUG
  ASSERT_NE(dummy, nullptr);
  dummy->inc();
  EXPECT_EQ(c.size(), 0u);
  EXPECT_EQ(count_samples(r.render(), "req_total"), 0u);
#else
  (void)dummy;
#endif
}

TEST(MetricsDeathTest, NegativeCounterIncrementAsserts) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  metrics_registry r;
  counter& c = r.counter("n_total", "n").with({});
  c.inc(2);
  EXPECT_DEBUG_DEATH(c.inc(-1), "only goes up");
  EXPECT_DEBUG_DEATH(c.inc(std::nan("")), "only goes up");
  EXPECT_EQ(c.value(), 2);  // unchanged either way (in debug builds the death ran in a child)
}
