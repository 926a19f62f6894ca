// Prometheus registry (metrics.hpp). Children live in std::map nodes owned through unique_ptr and
// are never erased, which is what makes the references handed out stable without reference
// counting on the hot path. render() snapshots the family list under the registry mutex and
// renders without it, so a callback gauge may itself register or update metrics.
#include "llmaterial/daemon/metrics.hpp"

#include <algorithm>
#include <cassert>
#include <charconv>
#include <cmath>
#include <type_traits>
#include <utility>

namespace llmaterial::daemon {
namespace {

bool is_name_start(char c, bool colon_ok) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || (colon_ok && c == ':');
}

bool is_name_char(char c, bool colon_ok) { return is_name_start(c, colon_ok) || (c >= '0' && c <= '9'); }

bool valid_name(std::string_view s, bool colon_ok) {
  if (s.empty() || !is_name_start(s.front(), colon_ok)) return false;
  return std::all_of(s.begin() + 1, s.end(), [&](char c) { return is_name_char(c, colon_ok); });
}

bool valid_label_names(const std::vector<std::string>& names, bool is_histogram) {
  for (auto it = names.begin(); it != names.end(); ++it) {
    const std::string& n = *it;
    if (!valid_name(n, false) || n.starts_with("__") || (is_histogram && n == "le")) return false;
    if (std::find(names.begin(), it, n) != it) return false;  // duplicate
  }
  return true;
}

bool valid_bounds(const std::vector<double>& b) {
  if (!std::all_of(b.begin(), b.end(), [](double x) { return std::isfinite(x); })) return false;
  return std::adjacent_find(b.begin(), b.end(), [](double x, double y) { return !(x < y); }) == b.end();
}

// Length of the valid UTF-8 sequence starting at s[i], or 0 if it is not one (overlong forms,
// surrogates and code points above U+10FFFF are invalid, as Prometheus' parser sees them).
std::size_t utf8_sequence_length(std::string_view s, std::size_t i) {
  const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = byte(i);
  if (c < 0x80) return 1;
  std::size_t n = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // allowed range of the second byte
  if (c >= 0xC2 && c <= 0xDF) {
    n = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 3;
    if (c == 0xE0) lo = 0xA0;
    if (c == 0xED) hi = 0x9F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 4;
    if (c == 0xF0) lo = 0x90;
    if (c == 0xF4) hi = 0x8F;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  if (byte(i + 1) < lo || byte(i + 1) > hi) return 0;
  for (std::size_t k = 2; k < n; ++k) {
    if (byte(i + k) < 0x80 || byte(i + k) > 0xBF) return 0;
  }
  return n;
}

bool clean_label_value(std::string_view v) {
  if (v.size() > max_label_value_bytes) return false;
  for (std::size_t i = 0; i < v.size();) {
    const std::size_t n = utf8_sequence_length(v, i);
    if (n == 0) return false;
    i += n;
  }
  return true;
}

// Replaces invalid bytes by U+FFFD and cuts at a code point boundary: one bad value must not make
// the whole scrape unparsable, and a huge value must not defeat the memory bound.
std::string sanitize_label_value(std::string_view v) {
  static constexpr std::string_view replacement = "\xEF\xBF\xBD";
  std::string out;
  for (std::size_t i = 0; i < v.size();) {
    std::size_t n = utf8_sequence_length(v, i);
    const std::string_view piece = n == 0 ? replacement : v.substr(i, n);
    if (out.size() + piece.size() > max_label_value_bytes) break;
    out += piece;
    i += n == 0 ? 1 : n;
  }
  return out;
}

void append_number(std::string& out, double v) {
  if (std::isnan(v)) {
    out += "NaN";
  } else if (std::isinf(v)) {
    out += v > 0 ? "+Inf" : "-Inf";
  } else {
    char buf[64];
    std::to_chars_result r;
    if (v == std::trunc(v) && std::fabs(v) < 1e15) {
      r = std::to_chars(buf, buf + sizeof buf, static_cast<long long>(v));
    } else {
      r = std::to_chars(buf, buf + sizeof buf, v);  // shortest round-trip form
    }
    out.append(buf, r.ptr);
  }
}

void append_escaped(std::string& out, std::string_view s, bool quotes) {
  for (char c : s) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else if (quotes && c == '"') {
      out += "\\\"";
    } else {
      out += c;
    }
  }
}

// {a="x",b="y"} — or {a="x",le="0.5"} with the histogram's bucket label; nothing without labels.
void append_labels(std::string& out, const std::vector<std::string>& names, const std::vector<std::string>& values,
                   const double* le = nullptr) {
  if (names.empty() && le == nullptr) return;
  out += '{';
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += ',';
    out += names[i];
    out += "=\"";
    append_escaped(out, values[i], true);
    out += '"';
  }
  if (le != nullptr) {
    if (!names.empty()) out += ',';
    out += "le=\"";
    append_number(out, *le);
    out += '"';
  }
  out += '}';
}

void append_header(std::string& out, std::string_view name, std::string_view help, std::string_view type) {
  out += "# HELP ";
  out += name;
  out += ' ';
  append_escaped(out, help, false);
  out += "\n# TYPE ";
  out += name;
  out += ' ';
  out += type;
  out += '\n';
}

template <class Child>
constexpr std::string_view type_name() {
  if constexpr (std::is_same_v<Child, counter>) {
    return "counter";
  } else if constexpr (std::is_same_v<Child, gauge>) {
    return "gauge";
  } else {
    return "histogram";
  }
}

class callback_family final : public detail::family_base {
 public:
  callback_family(std::string name, std::string help, std::function<double()> fn)
      : name_(std::move(name)), help_(std::move(help)), fn_(std::move(fn)) {}

  void render(std::string& out) const override {
    std::lock_guard lock(fn_mutex_);
    if (!fn_) return;  // removed or replaced after render() took its snapshot
    append_header(out, name_, help_, "gauge");
    double v = 0;
    try {
      v = fn_();
    } catch (...) {
      return;  // a broken callback costs its own sample, not the scrape
    }
    out += name_;
    out += ' ';
    append_number(out, v);
    out += '\n';
  }

  // Waits for a render() that is calling fn, so the caller may destroy what fn refers to.
  void retire() {
    std::lock_guard lock(fn_mutex_);
    fn_ = nullptr;
  }

 private:
  std::string name_;
  std::string help_;
  mutable std::mutex fn_mutex_;  // held while fn_ runs
  std::function<double()> fn_;
};

}  // namespace

std::vector<double> default_latency_buckets_ms() {
  return {0.5, 1, 2.5, 5, 10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000, 30000};
}

void counter::inc(double amount) {
  if (!(amount >= 0)) {
    assert(false && "counter::inc: a counter only goes up (negative or NaN amount)");
    return;
  }
  value_.fetch_add(amount, std::memory_order_relaxed);
}

double counter::value() const { return value_.load(std::memory_order_relaxed); }

void gauge::set(double v) { value_.store(v, std::memory_order_relaxed); }
void gauge::inc(double amount) { value_.fetch_add(amount, std::memory_order_relaxed); }
void gauge::dec(double amount) { value_.fetch_sub(amount, std::memory_order_relaxed); }
double gauge::value() const { return value_.load(std::memory_order_relaxed); }

histogram::histogram(std::span<const double> upper_bounds)
    : bounds_(upper_bounds.begin(), upper_bounds.end()),
      counts_(std::make_unique<std::atomic<std::uint64_t>[]>(bounds_.size() + 1)) {
  assert(valid_bounds(bounds_) && "histogram bounds must be finite and strictly increasing");
}

void histogram::observe(double v) {
  if (std::isnan(v)) return;
  // Bucket i holds bounds_[i-1] < v <= bounds_[i]: "le" is inclusive.
  const auto i = static_cast<std::size_t>(std::lower_bound(bounds_.begin(), bounds_.end(), v) - bounds_.begin());
  counts_[i].fetch_add(1, std::memory_order_relaxed);
  sum_.fetch_add(v, std::memory_order_relaxed);
}

std::uint64_t histogram::count() const {
  std::uint64_t n = 0;
  for (std::size_t i = 0; i <= bounds_.size(); ++i) n += counts_[i].load(std::memory_order_relaxed);
  return n;
}

double histogram::sum() const { return sum_.load(std::memory_order_relaxed); }

std::uint64_t histogram::bucket_count(std::size_t i) const {
  assert(i <= bounds_.size());
  return i <= bounds_.size() ? counts_[i].load(std::memory_order_relaxed) : 0;
}

template <class Child>
metric_family<Child>::metric_family(std::string name, std::string help, std::vector<std::string> label_names,
                                    std::vector<double> upper_bounds)
    : name_(std::move(name)),
      help_(std::move(help)),
      label_names_(std::move(label_names)),
      upper_bounds_(std::move(upper_bounds)),
      dummy_(make_child()) {
  if (label_names_.empty()) children_.emplace(std::vector<std::string>{}, make_child());  // rendered from the start
}

template <class Child>
std::unique_ptr<Child> metric_family<Child>::make_child() const {
  if constexpr (std::is_same_v<Child, histogram>) {
    return std::make_unique<histogram>(upper_bounds_);
  } else {
    return std::make_unique<Child>();
  }
}

template <class Child>
Child& metric_family<Child>::with(const std::vector<std::string>& label_values) {
  if (label_values.size() != label_names_.size()) {
    assert(false && "metric_family::with: one value per label name");
    return *dummy_;
  }
  std::vector<std::string> sanitized;
  const std::vector<std::string>* key = &label_values;
  if (!std::all_of(label_values.begin(), label_values.end(), clean_label_value)) {
    sanitized.reserve(label_values.size());
    for (const std::string& v : label_values) sanitized.push_back(sanitize_label_value(v));
    key = &sanitized;
  }
  std::lock_guard lock(mutex_);
  if (auto it = children_.find(*key); it != children_.end()) return *it->second;
  if (children_.size() >= max_label_sets) {
    sanitized.assign(label_names_.size(), std::string(overflow_label_value));
    key = &sanitized;
    if (auto it = children_.find(*key); it != children_.end()) return *it->second;
  }
  return *children_.emplace(*key, make_child()).first->second;
}

template <class Child>
std::size_t metric_family<Child>::size() const {
  std::lock_guard lock(mutex_);
  return children_.size();
}

template <class Child>
void metric_family<Child>::render(std::string& out) const {
  append_header(out, name_, help_, type_name<Child>());
  std::lock_guard lock(mutex_);
  for (const auto& [values, child] : children_) {
    if constexpr (std::is_same_v<Child, histogram>) {
      // Read each bucket once and derive _count from them, so _count always equals le="+Inf".
      std::uint64_t cumulative = 0;
      for (std::size_t i = 0; i <= upper_bounds_.size(); ++i) {
        cumulative += child->bucket_count(i);
        const double le = i < upper_bounds_.size() ? upper_bounds_[i] : HUGE_VAL;
        out += name_;
        out += "_bucket";
        append_labels(out, label_names_, values, &le);
        out += ' ';
        append_number(out, static_cast<double>(cumulative));
        out += '\n';
      }
      out += name_;
      out += "_sum";
      append_labels(out, label_names_, values);
      out += ' ';
      append_number(out, child->sum());
      out += '\n';
      out += name_;
      out += "_count";
      append_labels(out, label_names_, values);
      out += ' ';
      append_number(out, static_cast<double>(cumulative));
      out += '\n';
    } else {
      out += name_;
      append_labels(out, label_names_, values);
      out += ' ';
      append_number(out, child->value());
      out += '\n';
    }
  }
}

template class metric_family<counter>;
template class metric_family<gauge>;
template class metric_family<histogram>;

metrics_registry::metrics_registry() = default;
metrics_registry::~metrics_registry() = default;

template <class Family>
Family& metrics_registry::get_or_add(std::string name, std::string help, std::vector<std::string> label_names,
                                     std::vector<double> upper_bounds) {
  const auto matches = [&](detail::family_base* base) -> Family* {
    auto* f = dynamic_cast<Family*>(base);
    return f != nullptr && f->name_ == name && f->label_names_ == label_names && f->upper_bounds_ == upper_bounds
               ? f
               : nullptr;
  };
  const bool valid = valid_name(name, true) &&
                     valid_label_names(label_names, std::is_same_v<Family, histogram_family>) &&
                     valid_bounds(upper_bounds);
  std::lock_guard lock(mutex_);
  if (valid) {
    auto it = families_.find(name);
    if (it == families_.end()) {
      std::shared_ptr<Family> f(new Family(name, std::move(help), std::move(label_names), std::move(upper_bounds)));
      families_.emplace(std::move(name), f);
      return *f;
    }
    if (Family* f = matches(it->second.get())) return *f;
    assert(false && "metrics_registry: name registered with another type, labels or buckets");
  } else {
    assert(false && "metrics_registry: invalid metric name, label names or bucket bounds");
  }
  // Release builds: a detached family, reused for the same wrong signature so that a call site on
  // a request path does not leak one per request.
  for (const auto& o : orphans_) {
    if (Family* f = matches(o.get())) return *f;
  }
  std::shared_ptr<Family> f(new Family(name, std::move(help), std::move(label_names), std::move(upper_bounds)));
  orphans_.push_back(f);
  return *f;
}

counter_family& metrics_registry::counter(std::string name, std::string help, std::vector<std::string> label_names) {
  return get_or_add<counter_family>(std::move(name), std::move(help), std::move(label_names), {});
}

gauge_family& metrics_registry::gauge(std::string name, std::string help, std::vector<std::string> label_names) {
  return get_or_add<gauge_family>(std::move(name), std::move(help), std::move(label_names), {});
}

histogram_family& metrics_registry::histogram(std::string name, std::string help,
                                              std::vector<double> bucket_upper_bounds,
                                              std::vector<std::string> label_names) {
  if (!bucket_upper_bounds.empty() && bucket_upper_bounds.back() == HUGE_VAL) bucket_upper_bounds.pop_back();
  return get_or_add<histogram_family>(std::move(name), std::move(help), std::move(label_names),
                                      std::move(bucket_upper_bounds));
}

void metrics_registry::gauge_callback(std::string name, std::string help, std::function<double()> fn) {
  if (!valid_name(name, true)) {
    assert(false && "metrics_registry::gauge_callback: invalid metric name");
    return;
  }
  std::shared_ptr<detail::family_base> replaced;
  {
    std::lock_guard lock(mutex_);
    auto it = families_.find(name);
    if (it != families_.end() && dynamic_cast<callback_family*>(it->second.get()) == nullptr) {
      assert(false && "metrics_registry::gauge_callback: name taken by a counter, gauge or histogram");
      return;
    }
    auto fresh = std::make_shared<callback_family>(name, std::move(help), std::move(fn));
    if (it == families_.end()) {
      families_.emplace(std::move(name), std::move(fresh));
    } else {
      replaced = std::exchange(it->second, std::move(fresh));
    }
  }
  // Outside the registry mutex: retire() waits for a running fn, and fn may take that mutex.
  if (replaced) static_cast<callback_family&>(*replaced).retire();
}

void metrics_registry::remove_gauge_callback(std::string_view name) {
  std::shared_ptr<detail::family_base> removed;
  {
    std::lock_guard lock(mutex_);
    auto it = families_.find(name);
    if (it == families_.end() || dynamic_cast<callback_family*>(it->second.get()) == nullptr) return;
    removed = std::move(it->second);
    families_.erase(it);
  }
  static_cast<callback_family&>(*removed).retire();
}

std::string metrics_registry::render() const {
  std::vector<std::shared_ptr<const detail::family_base>> snapshot;
  {
    std::lock_guard lock(mutex_);
    snapshot.reserve(families_.size());
    for (const auto& [name, family] : families_) snapshot.push_back(family);
  }
  std::string out;
  for (const auto& family : snapshot) family->render(out);
  return out;
}

}  // namespace llmaterial::daemon
