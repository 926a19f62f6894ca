#pragma once
/// Raw-capture simulator: physical-optics bodies, point clutter and thermal noise turned into the
/// IF samples of conventions.md §2 for every (frame, loop, TX slot, RX) of a radar config, plus the
/// ground truth of every object. Pure: no files; encode the cube with encode_capture (capture.hpp).
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/geometry.hpp"
#include "llmaterial/dsp/physical_optics.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/radar_cube.hpp"

namespace llmaterial::dsp {

/// The paper-consistent IWR6843ISK configuration (formats.md §3.5), byte-identical to
/// config/iwr6843isk_paper.cfg. Q-first (adcbufCfg SampleSwap 1), 256 samples, TX0/TX2/TX1, 32 loops.
std::string_view paper_radar_cfg_text() noexcept;

// ---------------------------------------------------------------------------------------------
// Materials catalogue (materials.md §2 permittivities at 60 GHz, categories of conventions.md §5)

/// One named material. `mat` is PEC or a half-space; walls are built from `mat.bulk` by the caller.
struct catalogue_material {
  std::string name;      ///< snake_case key, e.g. "soda_lime_glass"
  std::string category;  ///< conventions.md §5 category
  material mat;
  std::string note;      ///< value and provenance, e.g. "6.31 − j0.26, ITU-R P.2040-3 (materials.md §2)"
};

/// All catalogue materials (metal, soda_lime_glass, borosilicate_glass, porcelain, alumina, pet,
/// hdpe, pp, abs, pmma, dry_wood, water, ice, concrete, foam and a few more). Water is the Liebe
/// double-Debye model at 20 °C, evaluated at each frequency of the sweep.
const std::vector<catalogue_material>& material_catalogue();
/// Case-insensitive look-up; '-' and ' ' count as '_' ("PET", "soda-lime glass"). nullptr if unknown.
const catalogue_material* find_material(std::string_view name);

// ---------------------------------------------------------------------------------------------
// Scene

/// One object: a PO body of a material, optionally moving radially.
struct scene_object {
  std::string name = "object";
  body shape;
  material mat;
  std::string material_name = "metal";  ///< for truth.json ("soda_lime_glass", "custom", ...)
  std::string category = "metal";       ///< conventions.md §5
  /// Radial velocity along the line of sight to the centre, m/s, positive = receding
  /// (conventions.md §2). The body translates rigidly along that line during the capture.
  double velocity_mps = 0.0;
};

/// A static point scatterer (table edge, wall, leakage): σ is taken as constant with range.
struct clutter_point {
  vec3 position_m{0.0, 2.0, 0.0};
  double rcs_m2 = 0.01;
};

/// Amplitude in ADC counts = gain·|E| (|E| = √σ/R² for a compact target): 550 puts a 63 mm metal
/// sphere with its front at 1 m (σ_eff ≈ 2.97e-3 m²) at ≈ 30 counts per sample.
inline constexpr double default_system_gain = 550.0;

/// A complete scene. With the defaults the sphere above has a per-sample SNR of
/// 30²/(2·2²) = 20.5 dB; after a 256-point range FFT (+24.1), 32-loop Doppler (+15.1) and 12
/// virtual channels (+10.8) the processed SNR is ≈ 70.5 dB with rectangular windows (≈ 67 dB with
/// Hann range and Doppler windows).
struct scene {
  std::vector<scene_object> objects;
  std::vector<clutter_point> clutter;
  double noise_std_counts = 2.0;  ///< std of each of I and Q, ADC counts, independent per chirp
  double system_gain = default_system_gain;
  int frames = 8;
  std::uint64_t seed = 1;
};

/// Ground truth of one object at the start of the capture (conventions.md §3 keys).
struct object_truth {
  std::string name, material, category;
  geometry_hint geometry;
  vec3 centre_m{};
  double range_m = 0;          ///< origin → nearest (specular) point of the body, m
  double angle_deg = 0;        ///< azimuth of the centre, atan2(x, y), positive toward +x
  double elevation_deg = 0;    ///< atan2(z, horizontal distance) of the centre
  double incidence_deg = 0;    ///< ψ: 0 for spheres and cylinders, |azimuth − yaw| for plates/boxes
  double velocity_mps = 0;
  double rcs_m2 = 0;           ///< effective σ at range_m, centre wavelength, with the material
  double rcs_band_mean_m2 = 0; ///< the same averaged (in power) over the sampled sweep (thin walls!)
  double sigma_pec_m2 = 0;     ///< same body as a perfect conductor
  double fresnel_coefficient = 0;                 ///< √(rcs/σ_PEC)
  double material_gamma0 = 0;                     ///< |Γ(θ = 0, f_c)| of the material alone
  std::optional<double> relative_permittivity;    ///< ε′ of the surface material; none for metal
  std::optional<double> apparent_permittivity;    ///< ((1+Γ_f)/(1−Γ_f))²; none when Γ_f ≥ 0.999
  double expected_amplitude_counts = 0;           ///< gain·√σ/R² per ADC sample (before noise)
};

/// Truth of one object for a radar with centre wavelength `wavelength_m`, sampled sweep
/// [f_lo, f_hi] (for rcs_band_mean_m2) and system gain. σ values are averaged over `channels`
/// (array_channels(cfg): what the radar measures; empty = monostatic at the origin).
object_truth compute_truth(const scene_object& obj, double wavelength_m, double f_lo_hz, double f_hi_hz,
                           double system_gain = default_system_gain,
                           std::span<const channel_elements> channels = {});

/// A simulated capture.
struct simulation {
  radar_cube cube;                  ///< frames × loops × virtual channels × samples, ADC counts
  std::vector<object_truth> truth;  ///< one per scene object, same order
  double elapsed_s = 0;             ///< wall time spent
};

/// Simulates `s` with `cfg` (complex sampling only). Static content is synthesised once per
/// (TX slot, RX) and reused for every chirp; moving objects are re-placed every frame and carry
/// the delay/Doppler of their motion chirp by chirp. Deterministic for a given seed.
/// Errors: invalid_argument naming the offending item ("scene.objects[1]: ...") for invalid
/// geometry, a body around the radar, negative noise, frames < 1, a cube over 2 GiB; invalid_config
/// for real-sampled configs.
result<simulation> simulate(const radar_config& cfg, const scene& s);

}  // namespace llmaterial::dsp
