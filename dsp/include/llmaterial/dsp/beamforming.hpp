#pragma once
/// Direction-of-arrival estimation on a linear array along x: steering vectors, sample
/// covariance (forward-backward averaged), Bartlett and Capon/MVDR spatial spectra, grid search
/// with sub-grid refinement. Sign convention (conventions.md §1–2): a source at azimuth θ
/// (positive toward +x) gives element phases −2π·x·sinθ/λ, so a(θ) = exp(−j·2π·x·sinθ/λ).
#include <cmath>
#include <complex>
#include <span>
#include <vector>

#include <Eigen/Dense>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/radar_config.hpp"

namespace llmaterial::dsp {

/// Largest array these functions accept; vectors and matrices use fixed-capacity storage of this
/// size so no beamforming call allocates.
inline constexpr int max_array_elements = 32;

/// Complex vector over array elements (fixed capacity, never heap-allocated).
using array_vector = Eigen::Matrix<std::complex<double>, Eigen::Dynamic, 1, Eigen::ColMajor, max_array_elements, 1>;
/// Complex element×element matrix (fixed capacity, never heap-allocated).
using array_matrix = Eigen::Matrix<std::complex<double>, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                                   max_array_elements, max_array_elements>;
/// Snapshots: one column per snapshot, one row per element (single precision, as the radar cube).
using snapshot_matrix = Eigen::Matrix<std::complex<float>, Eigen::Dynamic, Eigen::Dynamic>;

/// A linear array along x: element positions (metres) and the carrier wavelength (metres).
struct linear_array {
  std::vector<double> x_m;
  double wavelength_m = 0;
  int size() const { return static_cast<int>(x_m.size()); }
};

/// Validated array. Errors: invalid_argument for fewer than 1 or more than max_array_elements
/// elements, non-finite positions, or a non-positive wavelength.
result<linear_array> make_linear_array(std::vector<double> x_m, double wavelength_m);

/// The azimuth ULA of a radar config (cfg.azimuth_channels(), positions x_tx + x_rx, λ of the
/// sampled sweep's centre). Errors: invalid_config when the config has no azimuth channel.
result<linear_array> azimuth_array(const radar_config& cfg);

/// a(θ) = exp(−j·2π·x·sinθ/λ) into `out` (resized within its fixed capacity). No allocation.
void steering_vector(const linear_array& array, double angle_deg, array_vector& out);

/// R = (1/K)·Σ y yᴴ over the K columns of `snapshots` (rows must equal the array size). With
/// `forward_backward`, R ← (R + J·R*·J)/2 (J = exchange matrix): valid for arrays symmetric about
/// their centre (a ULA), it decorrelates coherent sources and doubles the effective snapshots.
/// No allocation. Errors: invalid_argument when there are no snapshots or too many elements.
result<void> sample_covariance(const Eigen::Ref<const snapshot_matrix>& snapshots, bool forward_backward,
                               array_matrix& out);

enum class doa_method { bartlett, capon };
/// "bartlett" / "capon".
const char* to_string(doa_method m) noexcept;

/// Default diagonal loading of the Capon covariance, relative to its mean diagonal
/// (δ = capon_default_loading · tr(R)/n, i.e. −20 dB below the average element power): enough to
/// keep the inverse stable with few snapshots (a single frame's loops, or a single snapshot with
/// forward-backward averaging) while still resolving sources 0.7 beamwidths apart at 20 dB SNR.
inline constexpr double capon_default_loading = 0.01;

class doa_grid;
struct doa_estimate;

/// A spatial spectrum for one covariance. Bartlett: P(θ) = aᴴRa/n²; Capon/MVDR:
/// P(θ) = 1/(aᴴ(R+δI)⁻¹a). Both give σ²/n for white noise of variance σ² and the source power at a
/// strong source's angle. Holds a pointer to `array`: it must outlive the spectrum. Not
/// thread-safe across concurrent calls on the same object only because of its scratch vector.
class spatial_spectrum {
 public:
  /// Errors: invalid_argument when R is not n×n for the array's n, loading < 0, or the loaded
  /// covariance is not positive definite (Capon).
  static result<spatial_spectrum> create(const linear_array& array, const array_matrix& covariance,
                                         doa_method method, double loading = capon_default_loading);
  /// Linear power at `angle_deg`.
  double power(double angle_deg) const;
  /// Linear power at sinθ = u (for grids uniform in u or with sinθ already at hand).
  double power_at_sine(double u) const;
  /// Power at each angle into `out` (same size). No allocation.
  void evaluate(std::span<const double> angles_deg, std::span<double> out) const;
  doa_method method() const { return method_; }
  /// δ actually added to the diagonal (0 for Bartlett).
  double loading_applied() const { return loading_; }

 private:
  friend doa_estimate estimate_doa(const spatial_spectrum&, const doa_grid&);
  double power_from_form(double q) const;  // the spectrum value for aᴴ·m_·a = q
  void prepare_uniform();
  double quadratic_form(double sin_theta) const;  // aᴴ·m_·a

  const linear_array* array_ = nullptr;
  doa_method method_ = doa_method::capon;
  array_matrix m_;  // R (Bartlett) or (R + δI)⁻¹ (Capon)
  double loading_ = 0;
  mutable array_vector a_;
  // Uniform arrays: aᴴMa = Re c₀ + 2·Re Σ_{m≥1} c_m·e^{jψm}, ψ = 2π·dx·sinθ/λ, c_m = Σ_{i−j=m} M_ij,
  // so one angle costs one sincos and n−1 complex products instead of n sincos and n² products.
  bool uniform_ = false;
  double psi_per_sin_ = 0;
  array_vector diag_sums_;
};

/// Angle search settings.
struct doa_options {
  double min_angle_deg = -90;
  double max_angle_deg = 90;
  double grid_step_deg = 0.5;   ///< coarse grid; refinement searches ±1 step around its peak
  double tolerance_deg = 1e-4;  ///< golden-section stopping width
};

/// A refined spectrum peak.
struct doa_estimate {
  double angle_deg = 0;
  double power = 0;           ///< linear spectrum value at angle_deg
  double grid_angle_deg = 0;  ///< coarse-grid peak before refinement
  bool at_search_edge = false;///< the grid peak is the first or last grid angle
};

/// Grid peak then golden-section refinement on [peak − step, peak + step] (the spectrum is
/// unimodal there for any step below half a beamwidth). No allocation.
doa_estimate estimate_doa(const spatial_spectrum& spectrum, const doa_options& options = {});

/// The coarse grid of estimate_doa for one array, precomputed: the grid angles' sines and, for a
/// uniform array, every grid angle's phasors e^{jmψ}, m = 1..n−1 (ψ = 2π·dx·sinθ/λ), which depend
/// only on the array and the options. Made once (allocates); then each spectrum evaluates the
/// whole grid with n−1 complex products per angle and no trigonometry.
class doa_grid {
 public:
  /// Errors: invalid_argument for an empty array.
  static result<doa_grid> create(const linear_array& array, const doa_options& options = {});
  const doa_options& options() const { return opt_; }
  int points() const { return points_; }

 private:
  friend doa_estimate estimate_doa(const spatial_spectrum&, const doa_grid&);
  doa_options opt_;
  int points_ = 0;
  int n_ = 0;                  // array elements
  double psi_per_sin_ = 0;     // 0: not a uniform array (the grid holds sines only)
  std::vector<double> sine_;   // per grid angle
  std::vector<double> er_, ei_;  // (n−1) × points, m-major: e^{jmψ_i} at [(m−1)·points + i]
};

/// estimate_doa(spectrum, grid.options()) with the grid precomputed: the same result, to the
/// last bit, when the spectrum's array is the grid's (otherwise it falls back to that call).
/// No allocation.
doa_estimate estimate_doa(const spatial_spectrum& spectrum, const doa_grid& grid);

/// Local maxima of a sampled spectrum no more than `floor_db` below its global maximum, strongest
/// first; writes up to out.size() indices and returns how many peaks there are in total.
int find_spectrum_peaks(std::span<const double> power, double floor_db, std::span<int> out);

/// Maximises a unimodal f on [lo, hi] by golden-section search to an interval width below `tol`.
/// Returns the abscissa; `f_best` receives f there. Used by the DoA and the sub-bin range refinement.
template <class F>
double maximize_golden_section(F&& f, double lo, double hi, double tol, double* f_best = nullptr) {
  constexpr double inv_phi = 0.6180339887498949;
  double a = lo, b = hi;
  double c = b - inv_phi * (b - a), d = a + inv_phi * (b - a);
  double fc = f(c), fd = f(d);
  while (b - a > tol) {
    if (fc >= fd) {
      b = d; d = c; fd = fc;
      c = b - inv_phi * (b - a);
      fc = f(c);
    } else {
      a = c; c = d; fc = fd;
      d = a + inv_phi * (b - a);
      fd = f(d);
    }
  }
  const double x = fc >= fd ? c : d;
  if (f_best) *f_best = fc >= fd ? fc : fd;
  return x;
}

}  // namespace llmaterial::dsp
