#include "llmaterial/dsp/em_estimation.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <iomanip>
#include <sstream>

namespace llmaterial::dsp {

namespace {

constexpr double pi = 3.14159265358979323846;
constexpr double deg = pi / 180.0;
constexpr double db_per_neper_power = 4.342944819032518;  // 10/ln 10

std::string num(double v, int prec = 4) {
  std::ostringstream os;
  os << std::setprecision(prec) << v;
  return os.str();
}

// 1-σ relative uncertainty of the mean linear SNR over the capture's frames. Three sources, as
// conventions.md §3 names them: the noise on the peak itself (|A+n|² has relative std √(2/SNR)),
// the frame-to-frame spread (which already contains the first, so the larger of the two is used),
// and the noise-floor estimate from M target-free cells per frame (relative std 1/√(M·F)).
double snr_rel_uncertainty(const target_stats& t) {
  const double f = std::max(1, t.frames);
  const double s = std::max(t.snr_linear, 1e-12);
  const double u_peak = std::sqrt(2.0 / s) / std::sqrt(f);
  const double u_spread = t.frames > 1 ? t.snr_std_linear / s / std::sqrt(f) : 0.0;
  const double u_noise = t.noise_cells > 0 ? 1.0 / std::sqrt(static_cast<double>(t.noise_cells) * f) : 0.1;
  const double u_sig = std::max(u_peak, u_spread);
  return std::sqrt(u_sig * u_sig + u_noise * u_noise);
}

// Cramér–Rao-type bound for a tone's frequency in FFT bins from the integrated SNR:
// σ_k = √6 / (2π·√SNR), widened by 1.2 for the Hann window's broader main lobe.
double tone_bin_std(double snr_total) { return 1.2 * std::sqrt(6.0) / (2.0 * pi * std::sqrt(std::max(snr_total, 1e-12))); }

double quad(double a, double b) { return std::sqrt(a * a + b * b); }

interval around(double v, double s) { return {v - s, v + s}; }
interval log_around(double v, double u) { return {v * std::exp(-u), v * std::exp(u)}; }

double largest_dimension(const geometry_hint& g) {
  switch (g.shape) {
    case shape_kind::sphere: return 2.0 * g.radius_m;
    case shape_kind::cylinder: return std::max(2.0 * g.radius_m, g.height_m);
    case shape_kind::plate: return std::max(g.width_m, g.height_m);
    case shape_kind::box: return std::max({g.width_m, g.height_m, g.depth_m});
  }
  return 0.0;
}

// Incidence at the specular point (conventions.md §4): spheres and cylinders turn a specular
// point toward the radar wherever they stand; a plate or box facing boresight is seen at the
// target's azimuth (the paper's choice).
double incidence_rad(const std::optional<geometry_hint>& g, double angle_deg) {
  if (!g) return 0.0;
  if (g->shape == shape_kind::plate || g->shape == shape_kind::box) return std::fabs(angle_deg) * deg;
  return 0.0;
}

}  // namespace

const char* to_string(normalization_mode m) noexcept {
  switch (m) {
    case normalization_mode::geometry: return "geometry";
    case normalization_mode::reference: return "reference";
    case normalization_mode::prca: return "prca";
  }
  return "prca";
}

double azimuth_beamwidth_rad(const radar_config& cfg) {
  const auto az = cfg.azimuth_channels();
  if (az.size() < 2) return pi;  // no azimuth aperture: the whole half-space is one beam
  const double k = 2.0 * pi / cfg.derived.wavelength_m;
  auto gain = [&](double u) {
    std::complex<double> s = 0;
    for (int v : az) s += std::polar(1.0, k * cfg.channels[static_cast<std::size_t>(v)].x_m * u);
    return std::norm(s) / (static_cast<double>(az.size()) * az.size());
  };
  // The main lobe falls monotonically to its first null; bisect for the half-power point in u.
  double lo = 0.0, hi = 1.0;
  for (double u = 1e-3; u <= 1.0; u += 1e-3) {
    if (gain(u) < 0.5) {
      hi = u;
      lo = u - 1e-3;
      break;
    }
  }
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (gain(mid) >= 0.5 ? lo : hi) = mid;
  }
  return 2.0 * std::asin(std::min(1.0, 0.5 * (lo + hi)));
}

result<calibration> make_calibration(const target_stats& sphere, double sphere_diameter_m,
                                     const radar_config& cfg, std::string processing_id) {
  if (!std::isfinite(sphere_diameter_m) || sphere_diameter_m <= 0.0 || sphere_diameter_m > 2.0) {
    return fail(error_kind::invalid_argument,
                "calibration: sphere diameter must be a finite number in (0, 2] metres (got " + num(sphere_diameter_m) + ")");
  }
  if (!(sphere.snr_linear > 0.0) || !std::isfinite(sphere.snr_linear) || !(sphere.range_m > 0.0)) {
    return fail(error_kind::no_target, "calibration: the sphere capture gave no usable target (SNR " +
                                           num(sphere.snr_linear) + ", range " + num(sphere.range_m) + " m)");
  }
  const double a = sphere_diameter_m / 2.0;
  calibration cal;
  cal.sphere_diameter_m = sphere_diameter_m;
  cal.sigma_cal_m2 = pi * a * a;
  // Geometric optics for a point source at the front range R: σ_eff = π a² (R/(R+a))² (the
  // reflected wave diverges from the sphere's focal point; materials.md §6 near-field table).
  const double r = sphere.range_m;
  cal.sigma_cal_effective_m2 = cal.sigma_cal_m2 * std::pow(r / (r + a), 2);
  cal.k_m2 = sphere.snr_linear * std::pow(r, 4) / cal.sigma_cal_effective_m2;  // paper eq. 5 solved for K
  const double f = std::max(1, sphere.frames);
  const double range_std = quad(sphere.range_std_m / std::sqrt(f),
                                tone_bin_std(sphere.snr_linear * f) * cfg.derived.range_bin_m);
  cal.k_rel_uncertainty = quad(snr_rel_uncertainty(sphere), 4.0 * range_std / r);
  cal.range_m = r;
  cal.angle_deg = sphere.angle_deg;
  cal.snr_db = 10.0 * std::log10(sphere.snr_linear);
  cal.frames = sphere.frames;
  cal.fingerprint = cfg.fingerprint();
  cal.fingerprint_text = cfg.fingerprint_text();
  cal.processing = std::move(processing_id);
  return cal;
}

result<void> check_calibration(const calibration& cal, const radar_config& cfg, const std::string& processing_id) {
  if (cal.fingerprint != cfg.fingerprint()) {
    // Explain field by field so the user sees which setting differs.
    std::istringstream a(cal.fingerprint_text), b(cfg.fingerprint_text());
    std::string la, lb, diffs;
    while (std::getline(a, la) && std::getline(b, lb)) {
      if (la != lb) diffs += (diffs.empty() ? "" : "; ") + std::string("calibration ") + la + " vs capture " + lb.substr(lb.find('=') + 1);
    }
    return fail(error_kind::mismatch,
                "calibration was recorded with another radar configuration (fingerprint " + cal.fingerprint +
                    ", capture " + cfg.fingerprint() + ")" + (diffs.empty() ? "" : ": " + diffs) +
                    ". Record a sphere capture with this configuration (llmaterial calibrate).");
  }
  if (cal.processing != processing_id) {
    return fail(error_kind::mismatch, "calibration was made with other processing settings (" + cal.processing +
                                          ") than this analysis (" + processing_id +
                                          "); SNR is only comparable under identical processing");
  }
  return {};
}

result<em_result> estimate_em(const target_stats& t, const calibration* cal, const radar_config& cfg,
                              const em_options& opt) {
  if (!std::isfinite(t.range_m) || t.range_m <= 0.0 || !std::isfinite(t.snr_linear) || t.snr_linear <= 0.0 ||
      !std::isfinite(t.angle_deg)) {
    return fail(error_kind::invalid_argument, "em estimation: the target measurement is not finite (range " +
                                                  num(t.range_m) + " m, SNR " + num(t.snr_linear) + ")");
  }
  std::optional<geometry_hint> geometry;
  if (opt.geometry) {
    auto g = validate(*opt.geometry);
    if (!g) return tl::unexpected(g.error());
    geometry = *g;
  }

  const auto& d = cfg.derived;
  em_result out;
  const double f = std::max(1, t.frames);
  const double snr_total = t.snr_linear * f;

  // --- Range, velocity, angle, SNR with their intervals.
  out.range_m = t.range_m;
  out.velocity_mps = t.velocity_mps;
  out.angle_deg = t.angle_deg;
  out.snr_db = 10.0 * std::log10(t.snr_linear);
  const double range_std = quad(t.range_std_m / std::sqrt(f), tone_bin_std(snr_total) * d.range_bin_m);
  const double vel_std = quad(t.velocity_std_mps / std::sqrt(f), tone_bin_std(snr_total) * d.velocity_resolution_mps);
  {
    // ULA bound on u = sin θ from the per-element SNR (the processed SNR sums all virtual channels).
    const int m = std::max(2, t.azimuth_elements > 0 ? t.azimuth_elements : static_cast<int>(cfg.azimuth_channels().size()));
    const double kd = 2.0 * pi * cfg.antenna.spacing_m / d.wavelength_m;
    const double snr_elem = snr_total / std::max(1, d.num_virtual);
    const double u_std = std::sqrt(6.0 / (kd * kd * m * (static_cast<double>(m) * m - 1.0) * std::max(snr_elem, 1e-12)));
    const double cos_t = std::max(0.2, std::cos(t.angle_deg * deg));
    const double ang_std = quad(t.angle_std_deg / std::sqrt(f), u_std / cos_t / deg);
    out.angle_iv = around(t.angle_deg, ang_std);
  }
  out.range_iv = around(t.range_m, range_std);
  out.velocity_iv = around(t.velocity_mps, vel_std);
  const double u_snr = snr_rel_uncertainty(t);
  out.snr_db_iv = around(out.snr_db, db_per_neper_power * u_snr);

  // --- Quality flags that do not need a calibration.
  em_flags& fl = out.flags;
  fl.pol = opt.pol;
  fl.low_snr = out.snr_db < opt.low_snr_db;
  fl.adc_clipping = t.clipped_fraction > 0.0;
  fl.fov_edge = t.at_fov_edge || std::fabs(t.angle_deg) > opt.fov_limit_deg - 5.0;
  if (geometry) {
    const double dmax = largest_dimension(*geometry);
    fl.near_field = t.range_m < 2.0 * dmax * dmax / d.wavelength_m;
  }
  const double psi = incidence_rad(geometry, t.angle_deg);
  fl.incidence_deg = psi / deg;
  fl.incidence_outside_model = fl.incidence_deg > opt.max_incidence_deg;
  if (fl.low_snr) out.notes.push_back("SNR " + num(out.snr_db, 3) + " dB is below " + num(opt.low_snr_db, 3) + " dB: every derived value is uncertain");
  if (fl.adc_clipping) out.notes.push_back("the ADC clipped (" + num(100.0 * t.clipped_fraction, 3) + " % of samples at the rails): the target's power is underestimated; reduce RX gain or move the object back");

  // --- Power reflection coefficient needs σ: PRCA and beamwidth (paper eq. 7).
  const double beam = azimuth_beamwidth_rad(cfg);
  out.beamwidth_deg = beam / deg;
  out.prca_m2 = d.range_resolution_m * t.range_m * beam;

  const bool have_k = cal != nullptr && cal->k_m2 > 0.0;
  fl.calibrated = have_k;
  double u_sigma = 0.0;
  if (have_k) {
    const double sigma = t.snr_linear * std::pow(t.range_m, 4) / cal->k_m2;  // paper eq. 5
    u_sigma = std::sqrt(u_snr * u_snr + cal->k_rel_uncertainty * cal->k_rel_uncertainty +
                        std::pow(4.0 * range_std / t.range_m, 2));
    out.rcs_m2 = sigma;
    out.rcs_iv = log_around(sigma, u_sigma);
    const double rho = sigma / out.prca_m2;  // paper eq. 7
    const double u_rho = quad(u_sigma, range_std / t.range_m);
    out.reflection_coefficient = rho;
    out.reflection_iv = log_around(rho, u_rho);
  }

  // --- Normalisation to Γ_f (conventions.md §4).
  std::optional<double> gamma2;  // σ/σ_PEC
  double u_gamma2 = 0.0;         // relative uncertainty of σ/σ_PEC
  if (opt.reference) {
    fl.normalization = normalization_mode::reference;
    const target_stats& r = opt.reference->stats;
    if (!(r.snr_linear > 0.0) || !(r.range_m > 0.0)) {
      return fail(error_kind::invalid_argument, "reference capture gave no usable target (SNR " + num(r.snr_linear) + ")");
    }
    // K cancels: Γ_f² = (SNR·R⁴)/(SNR_ref·R_ref⁴), corrected for how σ_PEC of the shape changes
    // between the two ranges (near-field bodies do not have a range-independent RCS).
    double corr = 1.0;
    if (geometry && opt.pec_model) {
      corr = opt.pec_model(*geometry, r.range_m, r.angle_deg) / opt.pec_model(*geometry, t.range_m, t.angle_deg);
    } else if (std::fabs(r.range_m - t.range_m) > 0.05 * t.range_m) {
      out.notes.push_back("reference stood at " + num(r.range_m, 3) + " m, target at " + num(t.range_m, 3) +
                          " m: without a geometry hint the range correction assumes a range-independent RCS");
    }
    gamma2 = (t.snr_linear * std::pow(t.range_m, 4)) / (r.snr_linear * std::pow(r.range_m, 4)) * corr;
    const double fr = std::max(1, r.frames);
    const double r_std = quad(r.range_std_m / std::sqrt(fr), tone_bin_std(r.snr_linear * fr) * d.range_bin_m);
    u_gamma2 = std::sqrt(u_snr * u_snr + std::pow(snr_rel_uncertainty(r), 2) + std::pow(4.0 * range_std / t.range_m, 2) +
                         std::pow(4.0 * r_std / r.range_m, 2));
    if (have_k) out.sigma_pec_m2 = *out.rcs_m2 / *gamma2;
  } else if (geometry) {
    fl.normalization = normalization_mode::geometry;
    if (!opt.pec_model) return fail(error_kind::internal, "geometry normalisation needs a σ_PEC model");
    if (have_k) {
      pec_estimate est;
      if (opt.pec_estimator) {
        est = opt.pec_estimator(*geometry, t.range_m, t.angle_deg);
      } else {
        est.sigma_m2 = opt.pec_model(*geometry, t.range_m, t.angle_deg);
      }
      const double pec = est.sigma_m2;
      if (!(pec > 0.0) || !std::isfinite(pec)) {
        return fail(error_kind::internal, "σ_PEC model returned " + num(pec) + " for the hinted geometry");
      }
      out.sigma_pec_m2 = pec;
      gamma2 = *out.rcs_m2 / pec;
      // A flat face's σ_PEC depends on its lateral position at the millimetre level: the spread
      // over the positions its measured azimuth allows is part of the normalisation's uncertainty.
      const double u_place = std::isfinite(est.placement_rel) ? std::max(0.0, est.placement_rel) : 0.0;
      u_gamma2 = std::sqrt(u_sigma * u_sigma + opt.geometry_model_rel * opt.geometry_model_rel + u_place * u_place);
      if (!est.note.empty()) out.notes.push_back(est.note);
    }
  } else {
    fl.normalization = normalization_mode::prca;
    fl.low_confidence = true;
    out.notes.push_back("no geometry hint or reference: Γ_f assumes the peak cell is a flat conducting facet filling the PRCA (the paper's assumption); treat it as low confidence");
    if (have_k) {
      // The local-specular facet of area A_r: σ_PEC = 4π A_r² / λ².
      const double pec = 4.0 * pi * out.prca_m2 * out.prca_m2 / (d.wavelength_m * d.wavelength_m);
      out.sigma_pec_m2 = pec;
      gamma2 = *out.rcs_m2 / pec;
      u_gamma2 = quad(u_sigma, opt.prca_model_rel);
    }
  }
  if (!have_k && !opt.reference) {
    out.notes.push_back("no calibration: σ, ρ, Γ_f and ε_r need a metal-sphere calibration (llmaterial calibrate) recorded with this radar configuration");
    return out;
  }

  // --- Γ_f = √(σ/σ_PEC) and ε_r (paper eqs. 15/16).
  const double gamma_raw = std::sqrt(*gamma2);
  const double u_gamma = 0.5 * u_gamma2;
  out.fresnel_unclamped = gamma_raw;
  const double gamma = std::min(gamma_raw, 1.0);
  out.fresnel_coefficient = gamma;
  out.fresnel_iv = interval{std::min(gamma_raw * std::exp(-u_gamma), 1.0), std::min(gamma_raw * std::exp(u_gamma), 1.0)};
  if (gamma_raw > 1.0) {
    out.notes.push_back("the target returned " + num(10.0 * std::log10(*gamma2), 3) +
                        " dB more than a perfect conductor of the assumed shape: Γ_f clamped to 1 (check the geometry hint or the calibration)");
  }
  fl.conductor_like = gamma >= opt.conductor_gamma;
  if (fl.conductor_like) {
    out.notes.push_back("Γ_f " + num(gamma, 3) + " ≥ " + num(opt.conductor_gamma, 3) + ": conductor-like, ε_r is not defined");
    return out;
  }
  auto inv = invert_fresnel(gamma, psi, opt.pol);
  if (!inv) {
    fl.incidence_outside_model = true;
    out.notes.push_back(inv.error().message);
    return out;
  }
  out.relative_permittivity = inv->eps_r;
  interval eps_iv;
  auto lo = invert_fresnel(std::max(0.0, gamma_raw * std::exp(-u_gamma)), psi, opt.pol);
  eps_iv.lo = lo ? lo->eps_r : 1.0;
  const double g_hi = gamma_raw * std::exp(u_gamma);
  if (g_hi < 1.0) {
    auto hi = invert_fresnel(g_hi, psi, opt.pol);
    if (hi) eps_iv.hi = hi->eps_r;
  }
  out.permittivity_iv = eps_iv;
  return out;
}

}  // namespace llmaterial::dsp
