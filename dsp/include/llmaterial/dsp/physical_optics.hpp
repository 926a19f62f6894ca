#pragma once
/// Physical-optics (PO) facet model of tabletop bodies in the radar's near field (materials.md §6,
/// conventions.md §1, §4). Pure functions on value types; thread-safe.
///
/// Frame: radar at the origin, boresight +y, +x right, +z up (conventions.md §1). Every body is
/// placed by its geometric centre (the middle of a cylinder's axis, not its base). Cylinder axes are
/// vertical; plates and boxes have their front face toward −y unless turned by `yaw_deg`.
///
/// Field normalisation (used by effective_rcs_m2 and the simulator): the scattered field of a unit
/// point source is scaled by √(4π), so that σ_eff = R⁴·|E|² reproduces the RCS in the far field and
/// gives the "effective" near-field RCS at front range R (materials.md §6 near-field warning).
#include <array>
#include <complex>
#include <span>
#include <vector>

#include "llmaterial/dsp/fresnel.hpp"
#include "llmaterial/dsp/geometry.hpp"
#include "llmaterial/dsp/radar_config.hpp"

namespace llmaterial::dsp {

/// A point or direction in the radar frame, metres.
using vec3 = std::array<double, 3>;

/// A scattering body: a geometry hint (dimensions) placed with its geometric centre at `centre_m`.
struct body {
  geometry_hint shape;
  vec3 centre_m{0.0, 1.0, 0.0};
  /// Rotation of plates and boxes about +z: the front-face normal is (−sin yaw, −cos yaw, 0), so
  /// yaw = the body's azimuth turns the face toward the radar. Ignored for spheres and cylinders.
  double yaw_deg = 0.0;
};

/// One homogeneous medium. Water is dispersive across the chirp (materials.md §2, ~10 % in ε′ over
/// 57–64 GHz), so it is evaluated with the Debye model at each frequency instead of a constant.
struct medium {
  cdouble eps{1.0, 0.0};       ///< ε = ε′ − jε″ (used when !debye_water)
  bool debye_water = false;    ///< use water_permittivity(f, temperature_c) instead of eps
  double temperature_c = 20.0;

  /// ε at `freq_hz`.
  cdouble permittivity(double freq_hz) const;
  /// A medium of constant permittivity.
  static medium constant(cdouble eps) { return medium{eps, false, 20.0}; }
  /// Pure water (Liebe 1991 double Debye) at `temperature_c`.
  static medium water(double temperature_c = 20.0) { return medium{{1.0, 0.0}, true, temperature_c}; }
};

/// One wall layer (front to back).
struct wall_layer {
  medium m;
  double thickness_m = 0.0;
};

enum class material_model {
  pec,         ///< perfect conductor: Γ = −1 for both polarisations (materials.md §5)
  half_space,  ///< a thick (or lossy) body: Fresnel half-space of `bulk`
  layered      ///< thin walls: air | layers... | backing (materials.md §4, characteristic matrices)
};

/// What a body is made of, as far as its surface reflection is concerned.
struct material {
  material_model model = material_model::pec;
  medium bulk;                     ///< half_space
  std::vector<wall_layer> layers;  ///< layered, front to back
  medium backing;                  ///< layered: what fills the container (air by default)

  /// Perfect electric conductor.
  static material pec() { return {}; }
  /// A half-space of `m` (a solid, thick body).
  static material half_space(const medium& m);
  /// One wall of `wall` (thickness in metres) with `backing` behind it (air: an empty container).
  static material wall(const medium& wall, double thickness_m, const medium& backing = {});

  /// ε′ of the surface material at `freq_hz` (the first layer of a wall); 0 for PEC.
  double surface_eps_real(double freq_hz) const;
  /// Optical thickness Σ t·Re√ε of the layers (0 unless layered): sets how fast Γ varies with f.
  double optical_thickness_m() const;
};

/// A pair of amplitude reflection coefficients (TE, TM), e^{+jωt} convention.
struct te_tm {
  cdouble te;
  cdouble tm;
};
/// Reflection of `mat` at local incidence `theta_rad` and `freq_hz`, with TM sign-aligned to TE so
/// that both equal Γ₀ at normal incidence: the backscattered co-polarised field is the same
/// physical wave there whatever the Fresnel sign convention of fresnel.hpp (its TM form is paper
/// eq. 8, +Γ₀ at ψ = 0 where TE is −Γ₀; the convention is probed once at run time).
te_tm reflection_te_tm(const material& mat, double theta_rad, double freq_hz);

/// Co-polarised reflection for a vertically polarised radar (materials.md §0 polarisation caveat):
/// Γ_co = Γ_TE·cos²φ + Γ_TM·sin²φ, φ = angle between the incident E and the TE direction.
cdouble reflection_co(const material& mat, double theta_rad, double cos2_phi, double freq_hz);

/// A flat facet of a tessellated surface.
struct facet {
  vec3 centre_m{};
  vec3 normal{};     ///< outward unit normal
  vec3 axis_u{};     ///< unit in-plane axis
  vec3 axis_v{};     ///< unit in-plane axis, ⟂ axis_u
  double extent_u_m = 0;  ///< full extent along axis_u
  double extent_v_m = 0;  ///< full extent along axis_v
  double area_m2 = 0;     ///< exact patch area (spherical/cylindrical patches), ≈ extent_u·extent_v
};

/// Facets of about `max_facet_m` (λ/4 is accurate with the linear-phase sinc correction) covering
/// the whole closed surface: sphere (latitude bands, polar axis +z), cylinder (side + both caps),
/// plate (both faces of a thin sheet), box (six faces). Areas sum to the exact surface area.
/// `max_facet_m` ≤ 0 or non-finite is replaced by 1 mm.
std::vector<facet> tessellate(const body& b, double max_facet_m);

/// The point of the body nearest to `from` (the origin by default): the specular point the radar
/// ranges for convex bodies facing it.
vec3 nearest_point(const body& b, const vec3& from = {0, 0, 0});
/// Distance from the origin to the body's nearest point, metres ("front range").
double front_range_m(const body& b);

/// A body of the hinted shape whose nearest point lies at `front_range_m` from the origin, with its
/// centre at azimuth `azimuth_deg` (atan2(x, y), positive toward +x) and at the radar's height
/// (z = 0). Plates and boxes face −y (boresight), so their incidence angle is the azimuth
/// (conventions.md §4, the paper's choice) unless `yaw_deg` turns them (yaw = azimuth faces the
/// radar). `centre_z_m` raises or lowers the centre; when the body cannot come that close at that
/// height it is put at the horizontal distance 0. Used for σ_PEC in the `geometry` normalisation.
body place_for_measurement(const geometry_hint& hint, double front_range_m, double azimuth_deg,
                           double centre_z_m = 0.0, double yaw_deg = 0.0);

/// The return of one lit facet for one TX/RX pair, without reflection coefficient and propagation
/// phase: the scattered field at frequency f is E = Σ j·Γ_co(θ, f)·weight·exp(−j2πf·path/c).
struct facet_return {
  double path_m = 0;      ///< r_t + r_r
  double weight = 0;      ///< √(4π)/λ·(n·û)·dA·sinc_u·sinc_v/(r_t·r_r), 1/m² (can be < 0 from sinc)
  double theta_rad = 0;   ///< local incidence angle, acos(n·û), û = bisector toward TX and RX
  double cos2_phi = 1;    ///< TE share of the vertically polarised incident field
};

/// Lit facets (n·(p_t − c) > 0 and n·(p_r − c) > 0) and their returns at `wavelength_m`.
std::vector<facet_return> facet_returns(std::span<const facet> facets, const vec3& tx_m,
                                        const vec3& rx_m, double wavelength_m);

/// Scattered field E (normalised so that σ_eff = R⁴|E|², see the file comment) for TX at `tx_m`
/// and RX at `rx_m`, single frequency c/wavelength_m, e^{+jωt} convention (propagation
/// e^{−jkr}). Γ is applied per 1° incidence bin (linear interpolation between bins).
cdouble scattered_field(std::span<const facet> facets, const material& mat, const vec3& tx_m,
                        const vec3& rx_m, double wavelength_m);

/// Effective monostatic RCS (m²) at the origin: σ_eff = R⁴·|E|², R = front_range_m(b), facets of
/// λ/4 (materials.md §6: → 4πA²/λ² for a far plate, πa²·(R/(R+a))² for a sphere, πR² for a near
/// plate, πaR²/(R+a) for a long near cylinder). ≈ 1–2 ms for a 20 cm cylinder at 1 m (facets are
/// streamed, not stored).
/// Returns 0 for a body that the origin cannot see (no lit facet) or that contains the origin.
double effective_rcs_m2(const body& b, const material& mat, double wavelength_m);

/// The elements behind one virtual channel: its TX (several when they fire in one chirp) and RX.
struct channel_elements {
  std::vector<vec3> tx_m;
  vec3 rx_m{};
};

/// Element positions of every virtual channel of `cfg` (conventions.md §1: (x, z) in units of d,
/// y = 0), in channel order. The simulator synthesises exactly these pairs.
std::vector<channel_elements> array_channels(const radar_config& cfg);

/// Effective RCS (m²) as the array measures it: R⁴ · mean over channels of |Σ_tx E(tx, rx)|²/n_tx²,
/// R = front_range_m(b). The radar's processed power is the non-coherent sum over virtual channels,
/// and for a flat face in its near field the bistatic pairs, a few centimetres apart, see different
/// Fresnel-zone edges (a 15 × 12 cm face at 0.6 m: +1.25 dB over the monostatic value at the
/// origin), so truth and σ_PEC must be averaged over the same pairs. With no channels this is the
/// monostatic effective_rcs_m2.
double effective_rcs_m2(const body& b, const material& mat, double wavelength_m,
                        std::span<const channel_elements> channels);

/// σ_PEC of a flat face (plate, or box front face) facing −y, placed by its measured azimuth.
///
/// In its near field a flat face's apparent azimuth is not the direction of its centre: the
/// array's bistatic pairs see different Fresnel-zone edges, and the beamformed direction swings
/// by up to ±0.9° with a lateral shift of a few millimetres (15 × 10 cm plate at 0.5–1.2 m), while
/// the array-averaged σ_PEC changes by up to 8 %/mm. The face is therefore placed where the same
/// physical-optics model *predicts* the measured azimuth: lateral offsets within ±`window_m` of
/// the azimuth ray whose predicted (Bartlett, centre-wavelength) azimuth crosses `azimuth_deg`.
/// Several offsets fit when the predicted azimuth oscillates (8–16 mm apart, σ_PEC up to ~2 dB
/// apart); `sigma_pec_m2` is the one nearest the azimuth ray drawn from the array's phase centre,
/// `naive_sigma_pec_m2` the azimuth ray through the origin, and min/max span all of them, so that
/// the caller can widen its interval (docs/physics.md §7). Grid offsets within 0.05° count too.
struct flat_face_pec {
  double sigma_pec_m2 = 0;   ///< at the chosen lateral position
  double sigma_min_m2 = 0;   ///< smallest σ_PEC over the azimuth-consistent positions
  double sigma_max_m2 = 0;   ///< largest
  double offset_m = 0;       ///< chosen centre offset along +x from the azimuth ray through the origin
  double naive_sigma_pec_m2 = 0;  ///< σ_PEC with the centre on the azimuth ray through the origin
  int candidates = 0;        ///< azimuth-consistent positions found (0: none, the best match is used)
  double window_m = 0;       ///< half-width of the searched lateral window
};
flat_face_pec flat_face_pec_from_azimuth(const geometry_hint& hint, double front_range_m, double azimuth_deg,
                                         const radar_config& cfg, double window_m = 0.0);

}  // namespace llmaterial::dsp
