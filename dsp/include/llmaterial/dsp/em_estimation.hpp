#pragma once
/// From a processed target to the electromagnetic parameters (conventions.md §3–4): metal-sphere
/// calibration K (paper eq. 5), RCS σ, power reflection coefficient ρ (eq. 7), Fresnel
/// coefficient Γ_f in three normalisation modes, relative permittivity ε_r (eqs. 15/16), each with
/// a 68 % interval, and the quality flags. Pure functions; thread-safe.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/fresnel.hpp"
#include "llmaterial/dsp/geometry.hpp"
#include "llmaterial/dsp/radar_config.hpp"

namespace llmaterial::dsp {

/// What processing measured for one target, aggregated over the capture's frames.
struct target_stats {
  double range_m = 0;
  double range_std_m = 0;       ///< frame-to-frame standard deviation
  double angle_deg = 0;
  double angle_std_deg = 0;
  double velocity_mps = 0;
  double velocity_std_mps = 0;
  double snr_linear = 0;        ///< mean over frames of peak power / noise power
  double snr_std_linear = 0;    ///< frame-to-frame standard deviation of the linear SNR
  int frames = 0;
  int noise_cells = 0;          ///< target-free cells behind the noise estimate (per frame)
  int integrated_samples = 0;   ///< N·L (samples × loops) behind one channel's peak
  int azimuth_elements = 0;     ///< elements of the azimuth array used for the angle
  double clipped_fraction = 0;  ///< ADC components at the rails
  bool at_fov_edge = false;     ///< within a few degrees of the search window or the ±60° FoV
};

/// A metal-sphere calibration (conventions.md §3): K = SNR_cal·R_cal⁴/σ_cal.
struct calibration {
  double k_m2 = 0;                  ///< K in m⁴/m² (SNR·R⁴/σ)
  double k_rel_uncertainty = 0;     ///< 1-σ relative uncertainty of K
  double sphere_diameter_m = 0;
  double sigma_cal_m2 = 0;          ///< π(d/2)², the optical-region RCS the contract names
  double sigma_cal_effective_m2 = 0;///< near-field-consistent RCS at the measured front range (used in K)
  double range_m = 0;
  double angle_deg = 0;
  double snr_db = 0;
  int frames = 0;
  std::string fingerprint;          ///< radar_config::fingerprint() of the capture
  std::string fingerprint_text;     ///< the canonical text behind it (for mismatch messages)
  std::string processing;           ///< processing settings that must match (window, SNR method)
  std::string source;               ///< capture file name, for provenance
  std::string created_utc;
};

/// Builds a calibration from the processed sphere capture. The sphere's effective RCS at the
/// measured front range R is π a² (R/(R+a))² (geometric optics for a point source; → π a² far
/// away), so that K does not depend on where the sphere stood. Errors: invalid_argument for a
/// non-positive or non-finite diameter, no_target for a non-positive SNR.
result<calibration> make_calibration(const target_stats& sphere, double sphere_diameter_m,
                                     const radar_config& cfg, std::string processing_id);

/// Refuses a calibration recorded with another RF chain or other processing: mismatch, listing
/// the differing fields.
result<void> check_calibration(const calibration& cal, const radar_config& cfg,
                               const std::string& processing_id);

enum class normalization_mode { geometry, reference, prca };
const char* to_string(normalization_mode m) noexcept;

/// The metal object of `reference` mode, already processed with the same pipeline.
struct reference_measurement {
  target_stats stats;
};

/// Effective RCS of a perfect conductor of the hinted shape with its front surface at
/// `front_range_m` and azimuth `angle_deg` (m²), as this radar measures it. Supplied by the caller
/// so this module does not depend on the scattering model (the pipeline passes the
/// physical-optics model averaged over the radar's virtual channels).
using sigma_pec_model = std::function<double(const geometry_hint&, double front_range_m, double angle_deg)>;

/// σ_PEC with the relative (1-σ, natural-log) uncertainty of the body's placement and a note, for
/// bodies whose σ_PEC depends on where exactly they stand (flat faces in their near field,
/// docs/physics.md §7). Optional: when absent the geometry mode uses `sigma_pec_model`.
struct pec_estimate {
  double sigma_m2 = 0;
  double placement_rel = 0;
  std::string note;  ///< empty: nothing to say
};
using sigma_pec_estimator = std::function<pec_estimate(const geometry_hint&, double front_range_m, double angle_deg)>;

struct em_options {
  std::optional<geometry_hint> geometry;            ///< selects `geometry` mode when set
  std::optional<reference_measurement> reference;   ///< selects `reference` mode when set
  sigma_pec_model pec_model;                        ///< required for `geometry` mode
  sigma_pec_estimator pec_estimator;                ///< preferred over pec_model in `geometry` mode when set
  polarization pol = polarization::tm;              ///< paper eq. 8 is the TM form
  double conductor_gamma = 0.85;   ///< Γ_f at or above this is conductor-like (ρ ≥ 0.72; water is 0.69)
  double low_snr_db = 15.0;
  double fov_limit_deg = 60.0;
  double max_incidence_deg = 40.0; ///< beyond this the Fresnel model is flagged (materials.md §3)
  double geometry_model_rel = 0.12;///< 1-σ relative uncertainty of σ_PEC from a geometry hint
  double prca_model_rel = 1.0;     ///< 1-σ relative uncertainty of the PRCA assumption (×/÷ e)
};

/// A 68 % interval; `hi` absent means unbounded above (ε of a near-conductor).
struct interval {
  double lo = 0;
  std::optional<double> hi;
};

struct em_flags {
  normalization_mode normalization = normalization_mode::prca;
  bool calibrated = false;
  bool conductor_like = false;
  bool low_snr = false;
  bool adc_clipping = false;
  bool fov_edge = false;
  bool near_field = false;
  bool incidence_outside_model = false;
  bool low_confidence = false;
  polarization pol = polarization::tm;
  double incidence_deg = 0;
};

/// The eight parameters with intervals. Values that need a calibration (σ, ρ, Γ_f, ε_r) are
/// absent without one, except in `reference` mode where Γ_f needs none.
struct em_result {
  double range_m = 0;
  double velocity_mps = 0;
  double angle_deg = 0;
  double snr_db = 0;
  std::optional<double> rcs_m2;
  std::optional<double> reflection_coefficient;
  std::optional<double> fresnel_coefficient;
  std::optional<double> relative_permittivity;
  interval range_iv, velocity_iv, angle_iv, snr_db_iv;
  std::optional<interval> rcs_iv, reflection_iv, fresnel_iv, permittivity_iv;
  double prca_m2 = 0;               ///< A_r = ΔR·R·Δθ
  double beamwidth_deg = 0;         ///< Δθ used in A_r
  std::optional<double> sigma_pec_m2;
  std::optional<double> fresnel_unclamped; ///< Γ_f before clamping to [0, 1]
  em_flags flags;
  std::vector<std::string> notes;   ///< plain-language remarks (why a value is missing, ...)
};

/// Half-power beamwidth (radians) of the uniformly weighted azimuth array at boresight,
/// computed numerically from the virtual element positions and λ (≈12.8° for 8 elements at λ/2).
double azimuth_beamwidth_rad(const radar_config& cfg);

/// Runs conventions.md §3–4 on one target. `cal` may be null (then σ-derived values are absent).
/// Errors: invalid_argument for a non-finite measurement or a geometry hint that fails validate();
/// mismatch never (check_calibration is the caller's step).
result<em_result> estimate_em(const target_stats& target, const calibration* cal,
                              const radar_config& cfg, const em_options& options);

}  // namespace llmaterial::dsp
