#include "llmaterial/dsp/cfar.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

// Hot loops are compiled twice, an AVX2 body and the baseline (SSE2) default, chosen once at
// load time by the CPU (GCC target_clones). LLMATERIAL_SIMD_BASELINE_ONLY builds the default
// only (to check that both give the same results); so do non-x86 targets.
#if defined(LLMATERIAL_SIMD_BASELINE_ONLY) || !(defined(__x86_64__) || defined(__i386__))
#define LLM_SIMD_CLONES
#else
#define LLM_SIMD_CLONES __attribute__((target_clones("avx2", "default")))
#endif

namespace llmaterial::dsp {

namespace {

// Regularised upper incomplete gamma Q(K, x) = e^{−x} Σ_{i<K} x^i/i! for integer K, and its log
// (the log form keeps the far tail, where e^{−x} underflows, usable for log(1 − F)).
double log_upper_gamma(int k, double x) {
  if (x <= 0) return 0.0;
  double term = 1.0, sum = 1.0;
  for (int i = 1; i < k; ++i) {
    term *= x / i;
    sum += term;
  }
  return -x + std::log(sum);
}

// log of the regularised lower incomplete gamma P(K, x) = 1 − Q(K, x); the series form for small x
// avoids the cancellation of 1 − Q.
double log_lower_gamma(int k, double x) {
  if (x <= 0) return -std::numeric_limits<double>::infinity();
  if (x < k + 1.0) {
    double term = 1.0, sum = 1.0;
    for (int i = 1; i < 500; ++i) {
      term *= x / (k + i);
      sum += term;
      if (term < 1e-17 * sum) break;
    }
    return -x + k * std::log(x) - std::lgamma(k + 1.0) + std::log(sum);
  }
  return std::log1p(-std::exp(log_upper_gamma(k, x)));
}

// Bisection in log α of a Pfa(α) that decreases monotonically.
template <class F>
double solve_decreasing(F&& pfa_of, double target) {
  double lo = std::log(1e-8), hi = std::log(1e9);
  for (int it = 0; it < 100; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (pfa_of(std::exp(mid)) > target) lo = mid; else hi = mid;
    if (hi - lo < 1e-10) break;
  }
  return std::exp(0.5 * (lo + hi));
}

// OS-CFAR Pfa for Gamma(K) cells by Simpson quadrature over the k-th order statistic y of M cells:
// Pfa = ∫ f_(k)(y)·Q(K, α y) dy with f_(k) = k·C(M,k)·F^{k−1}(1−F)^{M−k}·f.
struct os_quadrature {
  std::vector<double> y, w;  // nodes and weights·f_(k)(y)
  os_quadrature(int m, int rank, int looks) {
    const int n = 3000;  // even; ~20 nodes per standard deviation of the order statistic
    const double y_max = looks + 20.0 * std::sqrt(static_cast<double>(looks)) + 40.0;
    const double h = y_max / n;
    const double log_coef = std::log(static_cast<double>(rank)) + std::lgamma(m + 1.0) -
                            std::lgamma(rank + 1.0) - std::lgamma(m - rank + 1.0);
    y.reserve(n);
    w.reserve(n);
    for (int i = 1; i <= n; ++i) {  // node 0 (y = 0) has zero density for looks > 1
      const double yi = i * h;
      const double simpson = (i == n) ? 1.0 : (i % 2 ? 4.0 : 2.0);
      const double log_f = (looks - 1) * std::log(yi) - yi - std::lgamma(static_cast<double>(looks));
      const double log_pdf = log_coef + (rank - 1) * log_lower_gamma(looks, yi) +
                             (m - rank) * log_upper_gamma(looks, yi) + log_f;
      y.push_back(yi);
      w.push_back(simpson * h / 3.0 * std::exp(log_pdf));
    }
  }
  double pfa(double alpha, int looks) const {
    double s = 0;
    for (std::size_t i = 0; i < y.size(); ++i) {
      if (w[i] == 0.0) continue;
      s += w[i] * std::exp(log_upper_gamma(looks, alpha * y[i]));
    }
    return s;
  }
};

// ---- cyclic CA-CFAR kernels ------------------------------------------------------------------
// Compiled twice (AVX2 and the baseline SSE2, chosen by the CPU at load time); same operations
// in the same order in both, so the thresholds do not depend on the CPU.

// Horizontal window sums of one map row, cyclic in columns, in double: outer[c] = Σ_{|j|≤hw}
// row[c+j], guard[c] = Σ_{|j|≤gc} row[c+j]; added to the previous row's running totals
// (prev_*), so next_* holds the column-wise prefix sums over rows of these window sums.
#pragma GCC diagnostic ignored "-Wpsabi"  // the 32-byte vector type never crosses a call
typedef double v4d __attribute__((vector_size(32)));
inline v4d load4(const double* p) {
  v4d v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

LLM_SIMD_CLONES
void cfar_window_sums(const float* __restrict map, int rows, int cols, int hw, int gc, double* __restrict pad,
                      double* __restrict tg, double* __restrict po, double* __restrict pg) {
  // Three passes, each reading what an earlier pass stored (loads straight after the stores
  // that made them, at other offsets, would stall on store forwarding):
  // 1. every row padded cyclically by hw columns each side (hw < cols: the window fits the map);
  const std::size_t cs = static_cast<std::size_t>(cols), pw = cs + 2 * static_cast<std::size_t>(hw);
  for (int r = 0; r < rows; ++r) {
    const float* row = map + r * cs;
    double* p = pad + r * pw;
    for (int c = 0; c < cols; ++c) p[hw + c] = row[c];
    for (int j = 0; j < hw; ++j) {
      p[j] = row[cols - hw + j];
      p[hw + cols + j] = row[j];
    }
  }
  // 2. guard-width sums tg[j] = Σ_{t<G} pad[j+t], G = 2gc+1;
  const int g = 2 * gc + 1, w = 2 * hw + 1;
  const int tn = static_cast<int>(pw) - g + 1;
  for (int r = 0; r < rows; ++r) {
    const double* p = pad + r * pw;
    double* t = tg + r * pw;
    int j = 0;
    for (; j + 4 <= tn; j += 4) {
      v4d s = load4(p + j);
      for (int k = 1; k < g; ++k) s += load4(p + j + k);
      std::memcpy(t + j, &s, sizeof s);
    }
    for (; j < tn; ++j) {
      double s = p[j];
      for (int k = 1; k < g; ++k) s += p[j + k];
      t[j] = s;
    }
  }
  // 3. the guard sum is one of them and the outer sum (width W = 2hw+1) ⌊W/G⌋ of them plus the
  //    remainder (4 additions per cell instead of 10 for the default 9 = 3·3), accumulated down
  //    the rows: po/pg row r+1 = column-wise prefix sums over rows 0..r.
  const int blocks = w / g;
  std::fill(po, po + cs, 0.0);
  std::fill(pg, pg + cs, 0.0);
  for (int r = 0; r < rows; ++r) {
    const double* p = pad + r * pw;
    const double* t = tg + r * pw;
    const double* prev_o = po + r * cs;
    const double* prev_g = pg + r * cs;
    double* next_o = po + (r + 1) * cs;
    double* next_g = pg + (r + 1) * cs;
    int c = 0;
    for (; c + 4 <= cols; c += 4) {
      v4d o = load4(t + c);
      for (int q = 1; q < blocks; ++q) o += load4(t + c + q * g);
      for (int k = blocks * g; k < w; ++k) o += load4(p + c + k);
      const v4d gs = load4(t + c + hw - gc) + load4(prev_g + c);
      o += load4(prev_o + c);
      std::memcpy(next_o + c, &o, sizeof o);
      std::memcpy(next_g + c, &gs, sizeof gs);
    }
    for (; c < cols; ++c) {
      double o = t[c];
      for (int q = 1; q < blocks; ++q) o += t[c + q * g];
      for (int k = blocks * g; k < w; ++k) o += p[c + k];
      next_o[c] = o + prev_o[c];
      next_g[c] = t[c + hw - gc] + prev_g[c];
    }
  }
}

// Thresholds of one row: (α/M)·max(training sum, 0) with the training sum from the prefix sums of
// the outer rows [r0, r1] and the guard rows [g0, g1]. Returns whether any cell exceeds it.
LLM_SIMD_CLONES
bool cfar_row_thresholds(const float* row, const double* o0, const double* o1, const double* g0,
                         const double* g1, double scale, int cols, double* thr) {
  int hits = 0;
  for (int c = 0; c < cols; ++c) {
    const double sum = (o1[c] - o0[c]) - (g1[c] - g0[c]);
    const double t = scale * (sum > 0.0 ? sum : 0.0);
    thr[c] = t;
    hits |= static_cast<double>(row[c]) > t;
  }
  return hits != 0;
}

}  // namespace

const char* to_string(cfar_kind k) noexcept { return k == cfar_kind::ordered_statistic ? "os" : "ca"; }

double ca_cfar_pfa(double alpha, int m, int looks) {
  const double t = alpha / m;
  if (looks <= 1) return std::exp(-m * std::log1p(t));
  const double mk = static_cast<double>(m) * looks;
  double s = 0;
  for (int i = 0; i < looks; ++i) {
    s += std::exp(std::lgamma(mk + i) - std::lgamma(mk) - std::lgamma(i + 1.0) + i * std::log(t) -
                  (mk + i) * std::log1p(t));
  }
  return s;
}

double ca_cfar_factor(double pfa, int m, int looks) {
  if (looks <= 1) return m * std::expm1(-std::log(pfa) / m);
  return solve_decreasing([&](double a) { return ca_cfar_pfa(a, m, looks); }, pfa);
}

double os_cfar_pfa(double alpha, int m, int rank, int looks) {
  if (looks <= 1) {
    double log_p = 0;
    for (int i = 0; i < rank; ++i) log_p += std::log((m - i) / (m - i + alpha));
    return std::exp(log_p);
  }
  return os_quadrature(m, rank, looks).pfa(alpha, looks);
}

double os_cfar_factor(double pfa, int m, int rank, int looks) {
  if (looks <= 1) return solve_decreasing([&](double a) { return os_cfar_pfa(a, m, rank, 1); }, pfa);
  const os_quadrature q(m, rank, looks);  // built once: only Q(K, αy) depends on α
  return solve_decreasing([&](double a) { return q.pfa(a, looks); }, pfa);
}

result<cfar_detector> cfar_detector::create(int rows, int cols, const cfar_options& o) {
  if (rows <= 0 || cols <= 0) {
    return fail(error_kind::invalid_argument, "cfar: map must have positive dimensions (got " +
                                                  std::to_string(rows) + "x" + std::to_string(cols) + ")");
  }
  if (o.guard_rows < 0 || o.guard_cols < 0 || o.train_rows < 0 || o.train_cols < 0) {
    return fail(error_kind::invalid_argument, "cfar: guard and training sizes must be >= 0");
  }
  if (!(o.pfa > 0.0 && o.pfa < 1.0)) {
    return fail(error_kind::invalid_argument, "cfar: pfa must be in (0, 1) (got " + std::to_string(o.pfa) + ")");
  }
  if (o.kind == cfar_kind::ordered_statistic && !(o.os_rank > 0.0 && o.os_rank <= 1.0)) {
    return fail(error_kind::invalid_argument, "cfar: os_rank must be in (0, 1]");
  }
  if (o.looks < 1) return fail(error_kind::invalid_argument, "cfar: looks must be >= 1");
  if (o.train_rows == 0 && o.train_cols == 0) {
    return fail(error_kind::invalid_argument, "cfar: the training region is empty (train_rows = train_cols = 0)");
  }
  cfar_detector d;
  d.opt_ = o;
  d.rows_ = rows;
  d.cols_ = cols;
  d.gc_ = o.guard_cols;
  d.tc_ = o.train_cols;
  if (o.cyclic_cols) {
    // A cyclic window wider than the map would count cells twice: shrink training, then guard.
    const int max_half = (cols - 1) / 2;
    while (d.gc_ + d.tc_ > max_half && d.tc_ > 0) --d.tc_;
    while (d.gc_ + d.tc_ > max_half && d.gc_ > 0) --d.gc_;
  }
  const int hw = o.cyclic_cols ? d.gc_ + d.tc_ : 0;
  const int max_m = (2 * (o.guard_rows + o.train_rows) + 1) * (2 * (d.gc_ + d.tc_) + 1);
  d.alpha_by_m_.assign(static_cast<std::size_t>(max_m) + 1, std::numeric_limits<double>::quiet_NaN());
  d.rank_by_m_.assign(static_cast<std::size_t>(max_m) + 1, 0);
  // Which training-cell counts occur depends only on the distance to the edges: enumerate them.
  std::vector<char> needed(static_cast<std::size_t>(max_m) + 1, 0);
  const int col_classes = o.cyclic_cols ? 1 : cols;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < col_classes; ++c) {
      int rank = 0;
      const int m = d.extent_cells(r, c, rank);
      if (m >= 0) needed[static_cast<std::size_t>(m)] = 1;
    }
  }
  bool any = false;
  for (int m = std::max(1, o.min_training); m <= max_m; ++m) {
    if (!needed[static_cast<std::size_t>(m)]) continue;
    any = true;
    if (o.kind == cfar_kind::cell_averaging) {
      d.alpha_by_m_[static_cast<std::size_t>(m)] = ca_cfar_factor(o.pfa, m, o.looks);
    } else {
      const int rank = std::clamp(static_cast<int>(std::lround(o.os_rank * m)), 1, m);
      d.rank_by_m_[static_cast<std::size_t>(m)] = rank;
      d.alpha_by_m_[static_cast<std::size_t>(m)] = os_cfar_factor(o.pfa, m, rank, o.looks);
    }
  }
  if (!any) {
    return fail(error_kind::invalid_argument, "cfar: no cell of a " + std::to_string(rows) + "x" +
                                                  std::to_string(cols) + " map has min_training = " +
                                                  std::to_string(o.min_training) + " training cells");
  }
  if (o.cyclic_cols) {
    // Column-wise prefix sums (over rows) of the outer and guard window sums, and one padded row.
    d.sat_.assign(2 * static_cast<std::size_t>(rows + 1) * cols, 0.0);
    d.padded_.assign(2 * static_cast<std::size_t>(rows) * (cols + 2 * hw), 0.0);
    d.row_thr_.assign(static_cast<std::size_t>(cols), 0.0);
  } else {
    d.sat_.assign(static_cast<std::size_t>(rows + 1) * (cols + 2 * hw + 1), 0.0);
  }
  for (int pc = 0; pc < cols + 2 * hw; ++pc) d.pad_src_.push_back(o.cyclic_cols ? ((pc - hw) % cols + cols) % cols : pc);
  d.scratch_.resize(static_cast<std::size_t>(max_m));
  d.raw_.reserve(static_cast<std::size_t>(std::max(1, o.max_detections)));
  d.detections_.reserve(static_cast<std::size_t>(std::max(1, o.max_detections)));
  return d;
}

// Training cells of the cell (r, c) after truncation; -1 if below min_training.
int cfar_detector::extent_cells(int r, int c, int& rank) const {
  const int gr = opt_.guard_rows, tr = opt_.train_rows;
  const int r0 = std::max(0, r - gr - tr), r1 = std::min(rows_ - 1, r + gr + tr);
  const int g0 = std::max(0, r - gr), g1 = std::min(rows_ - 1, r + gr);
  int outer_cols, guard_cols;
  if (opt_.cyclic_cols) {
    outer_cols = 2 * (gc_ + tc_) + 1;
    guard_cols = 2 * gc_ + 1;
  } else {
    outer_cols = std::min(cols_ - 1, c + gc_ + tc_) - std::max(0, c - gc_ - tc_) + 1;
    guard_cols = std::min(cols_ - 1, c + gc_) - std::max(0, c - gc_) + 1;
  }
  const int m = (r1 - r0 + 1) * outer_cols - (g1 - g0 + 1) * guard_cols;
  rank = (m >= 0 && m < static_cast<int>(rank_by_m_.size())) ? rank_by_m_[static_cast<std::size_t>(m)] : 0;
  return m >= std::max(1, opt_.min_training) ? m : -1;
}

int cfar_detector::training_cells(int row, int col) const {
  int rank = 0;
  return std::max(0, extent_cells(row, col, rank));
}

double cfar_detector::threshold_factor(int row, int col) const {
  int rank = 0;
  const int m = extent_cells(row, col, rank);
  return m < 0 ? std::numeric_limits<double>::quiet_NaN() : alpha_by_m_[static_cast<std::size_t>(m)];
}

result<std::span<const cfar_detection>> cfar_detector::detect(std::span<const float> map) {
  const std::size_t cells = static_cast<std::size_t>(rows_) * cols_;
  if (map.size() != cells) {
    return fail(error_kind::invalid_argument, "cfar: map has " + std::to_string(map.size()) +
                                                  " cells, the detector was made for " + std::to_string(rows_) +
                                                  "x" + std::to_string(cols_));
  }
  raw_.clear();
  detections_.clear();
  overflowed_ = false;
  const int gr = opt_.guard_rows, tr = opt_.train_rows;
  const int hw = opt_.cyclic_cols ? gc_ + tc_ : 0;
  const int w = cols_ + 2 * hw;  // padded width
  const auto at = [&](int r, int c) { return map[static_cast<std::size_t>(r) * cols_ + c]; };
  const auto wrap = [&](int c) { return ((c % cols_) + cols_) % cols_; };
  const auto push = [&](std::vector<cfar_detection>& v, const cfar_detection& d) {
    if (v.size() < v.capacity()) v.push_back(d); else overflowed_ = true;  // never reallocates
  };

  if (opt_.kind == cfar_kind::cell_averaging && opt_.cyclic_cols) {
    // Cyclic columns: every cell of a row has the same training-cell count, and the training sum
    // is (outer box − guard box), each the difference of two column-wise prefix sums over rows
    // of horizontal (cyclic) window sums. All in double, like a summed-area table, but with no
    // index arithmetic per cell and contiguous, vectorisable rows.
    const std::size_t cs = static_cast<std::size_t>(cols_);
    double* po = sat_.data();
    double* pg = po + (rows_ + 1) * cs;
    const std::size_t pw = cs + 2 * static_cast<std::size_t>(hw);
    double* pad = padded_.data();
    cfar_window_sums(map.data(), rows_, cols_, hw, gc_, pad, pad + rows_ * pw, po, pg);
    for (int r = 0; r < rows_; ++r) {
      int rank = 0;
      const int m = extent_cells(r, 0, rank);
      if (m < 0) continue;
      const int r0 = std::max(0, r - gr - tr), r1 = std::min(rows_ - 1, r + gr + tr);
      const int g0 = std::max(0, r - gr), g1 = std::min(rows_ - 1, r + gr);
      const float* row = map.data() + r * cs;
      if (!cfar_row_thresholds(row, po + r0 * cs, po + (r1 + 1) * cs, pg + g0 * cs, pg + (g1 + 1) * cs,
                               alpha_by_m_[static_cast<std::size_t>(m)] / m, cols_, row_thr_.data())) {
        continue;
      }
      for (int c = 0; c < cols_; ++c) {
        const double thr = row_thr_[static_cast<std::size_t>(c)];
        if (row[c] > thr) push(raw_, {r, c, row[c], static_cast<float>(thr)});
      }
    }
  } else if (opt_.kind == cfar_kind::cell_averaging) {
    // Summed-area table over the map padded cyclically in columns: every box sum is 4 look-ups.
    const std::size_t sw = static_cast<std::size_t>(w) + 1;
    for (int r = 0; r < rows_; ++r) {
      double row_sum = 0;
      const float* row = map.data() + static_cast<std::size_t>(r) * cols_;
      const double* above = sat_.data() + r * sw + 1;
      double* out = sat_.data() + (r + 1) * sw + 1;
      for (int pc = 0; pc < w; ++pc) {
        row_sum += row[pad_src_[static_cast<std::size_t>(pc)]];
        out[pc] = above[pc] + row_sum;
      }
    }
    const auto box = [&](int r0, int r1, int c0, int c1) {  // inclusive, padded column coordinates
      return sat_[(r1 + 1) * sw + c1 + 1] - sat_[r0 * sw + c1 + 1] - sat_[(r1 + 1) * sw + c0] + sat_[r0 * sw + c0];
    };
    for (int r = 0; r < rows_; ++r) {
      const int r0 = std::max(0, r - gr - tr), r1 = std::min(rows_ - 1, r + gr + tr);
      const int g0 = std::max(0, r - gr), g1 = std::min(rows_ - 1, r + gr);
      int rank = 0;
      const int m_row = opt_.cyclic_cols ? extent_cells(r, 0, rank) : 0;  // column-independent
      if (opt_.cyclic_cols && m_row < 0) continue;
      for (int c = 0; c < cols_; ++c) {
        const int m = opt_.cyclic_cols ? m_row : extent_cells(r, c, rank);
        if (m < 0) continue;
        const int pc = c + hw;
        const int oc0 = std::max(0, pc - gc_ - tc_), oc1 = std::min(w - 1, pc + gc_ + tc_);
        const int ic0 = std::max(0, pc - gc_), ic1 = std::min(w - 1, pc + gc_);
        const double sum = box(r0, r1, oc0, oc1) - box(g0, g1, ic0, ic1);
        const double thr = alpha_by_m_[static_cast<std::size_t>(m)] * std::max(sum, 0.0) / m;
        const float p = at(r, c);
        if (p > thr) push(raw_, {r, c, p, static_cast<float>(thr)});
      }
    }
  } else {
    for (int r = 0; r < rows_; ++r) {
      const int r0 = std::max(0, r - gr - tr), r1 = std::min(rows_ - 1, r + gr + tr);
      for (int c = 0; c < cols_; ++c) {
        int rank = 0;
        const int m = extent_cells(r, c, rank);
        if (m < 0) continue;
        int n = 0;
        const int c0 = opt_.cyclic_cols ? c - gc_ - tc_ : std::max(0, c - gc_ - tc_);
        const int c1 = opt_.cyclic_cols ? c + gc_ + tc_ : std::min(cols_ - 1, c + gc_ + tc_);
        for (int rr = r0; rr <= r1; ++rr) {
          const bool guard_row = std::abs(rr - r) <= gr;
          for (int cc = c0; cc <= c1; ++cc) {
            if (guard_row && std::abs(cc - c) <= gc_) continue;
            scratch_[static_cast<std::size_t>(n++)] = at(rr, opt_.cyclic_cols ? wrap(cc) : cc);
          }
        }
        auto kth = scratch_.begin() + (rank - 1);
        std::nth_element(scratch_.begin(), kth, scratch_.begin() + n);
        const double thr = alpha_by_m_[static_cast<std::size_t>(m)] * static_cast<double>(*kth);
        const float p = at(r, c);
        if (p > thr) push(raw_, {r, c, p, static_cast<float>(thr)});
      }
    }
  }

  if (!opt_.group_peaks) {
    for (const auto& d : raw_) push(detections_, d);
    return std::span<const cfar_detection>(detections_);
  }
  // Peak grouping: a detection survives if no 3×3 neighbour is stronger; on a plateau the first
  // cell in raster order wins, so a flat-topped target still yields exactly one detection.
  for (const auto& d : raw_) {
    bool peak = true;
    for (int dr = -1; dr <= 1 && peak; ++dr) {
      const int rr = d.row + dr;
      if (rr < 0 || rr >= rows_) continue;
      for (int dc = -1; dc <= 1; ++dc) {
        if (dr == 0 && dc == 0) continue;
        int cc = d.col + dc;
        if (opt_.cyclic_cols) cc = wrap(cc); else if (cc < 0 || cc >= cols_) continue;
        if (rr == d.row && cc == d.col) continue;  // a 1- or 2-column cyclic map meets itself
        const float q = at(rr, cc);
        const bool earlier = rr < d.row || (rr == d.row && cc < d.col);
        if (q > d.power || (earlier && q == d.power)) {
          peak = false;
          break;
        }
      }
    }
    if (peak) push(detections_, d);
  }
  return std::span<const cfar_detection>(detections_);
}

}  // namespace llmaterial::dsp
