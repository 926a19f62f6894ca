#pragma once
/// Two-dimensional CFAR detection on a power map (rows = range bins, columns = Doppler bins),
/// cell-averaging (summed-area table, O(cells)) or ordered-statistic, with 3×3 peak grouping.
#include <cstdint>
#include <span>
#include <vector>

#include "llmaterial/dsp/error.hpp"

namespace llmaterial::dsp {

enum class cfar_kind { cell_averaging, ordered_statistic };

/// "ca" / "os".
const char* to_string(cfar_kind k) noexcept;

/// CFAR design. Sizes are cells on each side of the cell under test; the training region is the
/// (2(g+t)+1) rectangle in both dimensions minus the guard rectangle and the cell itself.
struct cfar_options {
  cfar_kind kind = cfar_kind::cell_averaging;
  int guard_rows = 2;     ///< range guard cells each side (Hann main lobe is ±2 bins)
  int guard_cols = 1;     ///< Doppler guard cells each side
  int train_rows = 4;     ///< range training cells each side
  int train_cols = 3;     ///< Doppler training cells each side
  double pfa = 1e-5;      ///< design false-alarm probability per cell
  double os_rank = 0.75;  ///< OS: k = round(os_rank·M) (1-based rank among the M training cells)
  /// Cells are sums of this many independent exponential powers (non-coherent integration over
  /// virtual channels): noise ~ Gamma(looks). 1 = plain square-law cell. The threshold factor is
  /// solved for this distribution. 0 lets frame_processor use its number of virtual channels.
  int looks = 1;
  bool cyclic_cols = true;   ///< wrap the column (Doppler) dimension; rows are always truncated
  bool group_peaks = true;   ///< keep only detections that are the maximum of their 3×3 block
  int min_training = 4;      ///< cells with fewer training cells (near map edges) are not tested
  int max_detections = 1024; ///< capacity of the detection list; extra detections are dropped
};

/// One detection: where, its power and the threshold it crossed (same units as the map).
struct cfar_detection {
  int row = 0;
  int col = 0;
  float power = 0;
  float threshold = 0;
};

/// CA-CFAR threshold factor α (threshold = α · mean of the M training cells) for design `pfa`.
/// looks = 1: α = M·(Pfa^(−1/M) − 1) (square-law detector, exponential noise); looks K > 1:
/// solved from Pfa = Σ_{i<K} C(MK+i−1, i)·t^i/(1+t)^(MK+i), t = α/M (Gamma(K) noise).
double ca_cfar_factor(double pfa, int training_cells, int looks = 1);
/// CA-CFAR false-alarm probability for a factor α (inverse of ca_cfar_factor).
double ca_cfar_pfa(double alpha, int training_cells, int looks = 1);
/// OS-CFAR scale α (threshold = α · k-th smallest training cell) solving the OS-CFAR Pfa
/// equation numerically: looks = 1: Pfa = Π_{i=0}^{k−1} (M−i)/(M−i+α) (Rohling 1983); looks > 1:
/// Pfa = ∫ f_(k)(y)·Q(K, α·y) dy by quadrature. Monotone bisection in log α.
double os_cfar_factor(double pfa, int training_cells, int rank, int looks = 1);
/// OS-CFAR false-alarm probability for a scale α.
double os_cfar_pfa(double alpha, int training_cells, int rank, int looks = 1);

/// A CFAR detector for maps of one size. Sizes its buffers and threshold tables in create();
/// detect() does not allocate. Not thread-safe (owns scratch); one per worker thread.
class cfar_detector {
 public:
  /// Errors: invalid_argument for non-positive dimensions, negative sizes, pfa outside (0, 1),
  /// os_rank outside (0, 1], looks < 1, or a training region with no cells.
  static result<cfar_detector> create(int rows, int cols, const cfar_options& options);

  /// Runs CFAR on a row-major rows×cols map of non-negative powers. Returns the detections
  /// (row-major order), valid until the next call. Errors: invalid_argument on a size mismatch.
  result<std::span<const cfar_detection>> detect(std::span<const float> map);

  /// Detections of the last detect() call.
  std::span<const cfar_detection> detections() const { return detections_; }
  /// Every cell above threshold before peak grouping (what a noise estimate must exclude).
  std::span<const cfar_detection> raw_detections() const { return raw_; }
  /// True when the last call found more than max_detections (extra ones dropped).
  bool overflowed() const { return overflowed_; }
  /// Training cells and threshold factor used for a cell in row `row` (column-independent when
  /// columns are cyclic; for truncated columns, the value at column `col`).
  int training_cells(int row, int col = 0) const;
  double threshold_factor(int row, int col = 0) const;
  const cfar_options& options() const { return opt_; }
  /// Guard sizes after clamping the column extent to the map (a cyclic window must fit in it).
  int guard_rows() const { return opt_.guard_rows; }
  int guard_cols() const { return gc_; }
  int rows() const { return rows_; }
  int cols() const { return cols_; }

 private:
  cfar_detector() = default;
  int extent_cells(int row, int col, int& rank) const;

  cfar_options opt_;
  int rows_ = 0, cols_ = 0;
  int gc_ = 0, tc_ = 0;             // column guard/training after clamping to the map width
  std::vector<double> alpha_by_m_;  // threshold factor per training-cell count (NaN: unused)
  std::vector<int> rank_by_m_;      // OS rank per training-cell count
  std::vector<double> sat_;         // summed-area table (cyclic: prefix sums over rows of window sums)
  std::vector<double> row_thr_;     // thresholds of one row (cyclic CA)
  std::vector<double> padded_;      // the map padded cyclically in columns, and its guard-width sums
  std::vector<int> pad_src_;        // map column of each padded column
  std::vector<float> scratch_;      // OS training cells of one cell under test
  std::vector<cfar_detection> raw_;
  std::vector<cfar_detection> detections_;
  bool overflowed_ = false;
};

}  // namespace llmaterial::dsp
