#pragma once
/// A small Prometheus registry rendered in the text exposition format 0.0.4 (`GET /metrics`).
/// Families (counter, gauge, histogram) have fixed label names; each label-value combination is a
/// child created on first use and kept for the registry's lifetime, so references to families and
/// children stay valid and hot paths cache them. Updates on a child are lock-free atomics; finding
/// a child by label values takes the family's mutex. Memory is bounded against hostile input: a
/// family keeps at most `max_label_sets` combinations (later new ones all share one overflow child
/// whose every label is "other") and label values are cut to `max_label_value_bytes`.
/// Programming errors (conflicting registrations, invalid names, wrong label count, negative
/// counter increments) assert; release builds never have UB for them and keep the scrape valid
/// (see each function).
/// Thread-safe throughout: io and worker threads update while any thread renders.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace llmaterial::daemon {

/// Most label-value combinations one family keeps before new ones go to the overflow child.
inline constexpr std::size_t max_label_sets = 1000;
/// The value every label of the overflow child has.
inline constexpr std::string_view overflow_label_value = "other";
/// Label values longer than this many bytes are cut (at a UTF-8 code point boundary).
inline constexpr std::size_t max_label_value_bytes = 256;
/// The HTTP Content-Type of `metrics_registry::render()`'s output.
inline constexpr std::string_view metrics_content_type = "text/plain; version=0.0.4; charset=utf-8";

/// Latency histogram bounds in milliseconds, 0.5 ms … 30 s (for families named `…_ms`).
std::vector<double> default_latency_buckets_ms();

/// A monotonically increasing value. Lock-free; any thread.
class counter {
 public:
  /// Adds `amount` (≥ 0). A negative or NaN amount is a bug: assert; ignored in release builds.
  void inc(double amount = 1.0);
  /// The current value.
  double value() const;

 private:
  std::atomic<double> value_{0.0};
};

/// A value that goes up and down. Lock-free; any thread.
class gauge {
 public:
  /// Sets the value (any double, ±Inf and NaN included).
  void set(double v);
  /// Adds `amount`.
  void inc(double amount = 1.0);
  /// Subtracts `amount`.
  void dec(double amount = 1.0);
  /// The current value.
  double value() const;

 private:
  std::atomic<double> value_{0.0};
};

/// Counts observations into buckets `value ≤ upper bound` (rendered cumulatively, plus +Inf) and
/// sums them. Lock-free; any thread. A render racing with observe() may see _sum and the buckets
/// one observation apart; _count is always the +Inf bucket.
class histogram {
 public:
  /// `upper_bounds`: strictly increasing, finite (checked by metrics_registry::histogram).
  explicit histogram(std::span<const double> upper_bounds);
  /// Records one observation. NaN is ignored (it would poison _sum for good).
  void observe(double v);
  /// Observations so far.
  std::uint64_t count() const;
  /// Sum of the observations so far.
  double sum() const;
  /// Non-cumulative count of bucket `i` (i == bounds().size() is the +Inf bucket).
  std::uint64_t bucket_count(std::size_t i) const;
  /// The finite upper bounds, ascending.
  std::span<const double> bounds() const { return bounds_; }

 private:
  std::vector<double> bounds_;
  std::unique_ptr<std::atomic<std::uint64_t>[]> counts_;  // bounds_.size() + 1 (last = +Inf)
  std::atomic<double> sum_{0.0};
};

class metrics_registry;

namespace detail {
/// What the registry renders and compares on registration; not for callers.
class family_base {
 public:
  virtual ~family_base() = default;
  /// Appends "# HELP", "# TYPE" and the samples to `out`.
  virtual void render(std::string& out) const = 0;
};
}  // namespace detail

/// A metric family: one name, help text and label names; one child per label-value combination.
/// Made by metrics_registry, which owns it. Thread-safe.
template <class Child>
class metric_family final : public detail::family_base {
 public:
  /// The child for `label_values` (one per label name, in order), created on first use; the
  /// reference is valid for the registry's lifetime. Takes the family mutex and looks up a map, so
  /// cache the reference on hot paths. Invalid UTF-8 in a value is replaced by U+FFFD and values
  /// are cut to max_label_value_bytes (so different raw values may share a child). Once the family
  /// holds max_label_sets combinations, new ones get the overflow child (every label "other").
  /// Wrong number of values: a bug, assert; release builds return a child that is never rendered.
  Child& with(const std::vector<std::string>& label_values);
  /// The metric name.
  const std::string& name() const noexcept { return name_; }
  /// The label names, in order.
  const std::vector<std::string>& label_names() const noexcept { return label_names_; }
  /// Label-value combinations held (the overflow child included once created).
  std::size_t size() const;

  metric_family(const metric_family&) = delete;
  metric_family& operator=(const metric_family&) = delete;

 private:
  friend class metrics_registry;
  metric_family(std::string name, std::string help, std::vector<std::string> label_names,
                std::vector<double> upper_bounds);
  void render(std::string& out) const override;
  std::unique_ptr<Child> make_child() const;

  std::string name_;
  std::string help_;
  std::vector<std::string> label_names_;
  std::vector<double> upper_bounds_;  // histograms only
  mutable std::mutex mutex_;          // guards children_ (not the children's values)
  std::map<std::vector<std::string>, std::unique_ptr<Child>> children_;
  std::unique_ptr<Child> dummy_;  // answer to a wrong label count; never rendered
};

/// Counter family (TYPE counter).
using counter_family = metric_family<counter>;
/// Gauge family (TYPE gauge).
using gauge_family = metric_family<gauge>;
/// Histogram family (TYPE histogram: _bucket{le=…}, _sum, _count).
using histogram_family = metric_family<histogram>;

extern template class metric_family<counter>;
extern template class metric_family<gauge>;
extern template class metric_family<histogram>;

/// The registry behind `GET /metrics`. Not copyable or movable (it hands out references).
/// Thread-safe: registration, updates and render() from any threads.
class metrics_registry {
 public:
  /// An empty registry.
  metrics_registry();
  ~metrics_registry();
  metrics_registry(const metrics_registry&) = delete;
  metrics_registry& operator=(const metrics_registry&) = delete;

  /// The counter family `name` ([a-zA-Z_:][a-zA-Z0-9_:]*) with `label_names` ([a-zA-Z_][a-zA-Z0-9_]*,
  /// distinct, not starting "__"), e.g. counter("llmaterial_http_requests_total", "HTTP requests by
  /// route and status", {"route", "status"}). Registers it on first call; the same name again
  /// returns the same family (help of the first call kept). Invalid names, or the name taken with
  /// another type or other label names: a bug, assert; release builds return a working family that
  /// is never rendered. A family without labels renders its one sample (0) from the start.
  counter_family& counter(std::string name, std::string help, std::vector<std::string> label_names = {});
  /// The gauge family `name`; as counter().
  gauge_family& gauge(std::string name, std::string help, std::vector<std::string> label_names = {});
  /// The histogram family `name`; as counter(). `bucket_upper_bounds`: strictly increasing, finite
  /// (a trailing +Inf is accepted and dropped; +Inf is always rendered); the label "le" is reserved.
  /// Other bounds under a registered name are a conflict (assert).
  histogram_family& histogram(std::string name, std::string help, std::vector<double> bucket_upper_bounds,
                              std::vector<std::string> label_names = {});
  /// A gauge without labels whose value `fn` computes at each render(), e.g.
  /// gauge_callback("llmaterial_kb_documents", "Documents in the knowledge base", [&] { return n; }).
  /// `fn` runs on the rendering thread, so it must be thread-safe, cheap and non-blocking, and
  /// must not call gauge_callback/remove_gauge_callback (deadlock); an exception from it omits the
  /// sample. The same name again replaces help and fn. A name taken by a family: assert; ignored
  /// in release builds.
  void gauge_callback(std::string name, std::string help, std::function<double()> fn);
  /// Unregisters the callback gauge `name` (no-op when absent). Once it returns, its fn is never
  /// called again, so objects the fn refers to may then be destroyed.
  void remove_gauge_callback(std::string_view name);
  /// The exposition text: per family "# HELP", "# TYPE" and its samples, families sorted by name,
  /// children by label values; label values escaped (\\ \" \n), help text (\\ \n); numbers as
  /// integers when integral (below 1e15), else shortest round-trip, and +Inf, -Inf, NaN.
  std::string render() const;

 private:
  template <class Family>
  Family& get_or_add(std::string name, std::string help, std::vector<std::string> label_names,
                     std::vector<double> upper_bounds);

  mutable std::mutex mutex_;  // guards families_ and orphans_
  std::map<std::string, std::shared_ptr<detail::family_base>, std::less<>> families_;
  std::vector<std::shared_ptr<detail::family_base>> orphans_;  // release-build answers to bad registrations
};

}  // namespace llmaterial::daemon
