#include "llmaterial/dsp/simulator.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

namespace llmaterial::dsp {

std::string_view paper_radar_cfg_text() noexcept {
  // formats.md §3.5; must stay byte-identical to config/iwr6843isk_paper.cfg (a unit test checks).
  static constexpr std::string_view text =
      R"(% IWR6843ISK profile consistent with the LLMaterial paper (60 GHz start, 66 MHz/us, 3.96 GHz ramp, 10 Msps).
% 256 samples x 3 TX slots (TX0, TX2, TX1) x 32 loops x 4 RX; raw ADC over LVDS for the DCA1000.
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 7 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
lowPower 0 0
profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 158
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
chirpCfg 2 2 0 0 0 0 0 2
frameCfg 0 2 32 0 100 1 0
guiMonitor -1 1 0 0 0 0 0
cfarCfg -1 0 2 8 4 3 0 15.0 0
cfarCfg -1 1 0 4 2 3 1 15.0 0
multiObjBeamForming -1 1 0.5
calibDcRangeSig -1 0 -5 8 256
clutterRemoval -1 0
compRangeBiasAndRxChanPhase 0.0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0
measureRangeBiasAndRxChanPhase 0 1.5 0.2
aoaFovCfg -1 -90 90 -90 90
cfarFovCfg -1 0 0.25 18.0
cfarFovCfg -1 1 -6.0 6.0
extendedMaxVelocity -1 0
CQRxSatMonitor 0 3 4 63 0
CQSigImgMonitor 0 127 4
analogMonitor 0 0
lvdsStreamCfg -1 0 1 0
bpmCfg -1 0 0 0
calibData 0 0 0
sensorStart
)";
  return text;
}

// ---------------------------------------------------------------------------------------------
// Catalogue

const std::vector<catalogue_material>& material_catalogue() {
  // ε at 60 GHz from materials.md §2 (ε = ε′ − jε″; ε″ = tan δ·ε′ where only tan δ is given).
  static const std::vector<catalogue_material> cat = [] {
    auto hs = [](double re, double im) { return material::half_space(medium::constant({re, -im})); };
    std::vector<catalogue_material> v;
    v.push_back({"metal", "metal", material::pec(), "PEC; any metal ≥ a few µm thick, ρ > 0.99 (materials.md §5)"});
    v.push_back({"soda_lime_glass", "glass", hs(6.31, 0.26), "6.31 − j0.26, ITU-R P.2040-3 at 60 GHz (materials.md §2)"});
    v.push_back({"borosilicate_glass", "glass", hs(4.6, 0.046), "4.6 − j0.046, tan δ 0.01 (materials.md §2/§4, RECALL)"});
    v.push_back({"fused_silica", "glass", hs(3.8, 0.0004), "3.8, tan δ 1e-4 at 10 GHz (RFE)"});
    v.push_back({"porcelain", "ceramic", hs(6.0, 0.06), "6.0 − j0.06, nominal 5–7 (materials.md §2, RECALL)"});
    v.push_back({"alumina", "ceramic", hs(9.8, 0.001), "9.8, tan δ 1e-4 (RFE)"});
    v.push_back({"marble", "mineral", hs(7.07, 0.073), "7.07 − j0.073, ITU-R P.2040-3"});
    v.push_back({"concrete", "mineral", hs(5.24, 0.34), "5.24 − j0.34, ITU-R P.2040-3"});
    v.push_back({"plasterboard", "mineral", hs(2.73, 0.12), "2.73 − j0.12, ITU-R P.2040-3"});
    v.push_back({"pet", "plastic", hs(3.0, 0.03), "3.0 − j0.03 (AEL; tan δ RECALL)"});
    v.push_back({"hdpe", "plastic", hs(2.34, 0.0005), "2.34, tan δ 2e-4 (AEL)"});
    v.push_back({"pp", "plastic", hs(2.27, 0.0002), "2.27, tan δ 1e-4 (AEL)"});
    v.push_back({"abs", "plastic", hs(2.7, 0.02), "2.7 − j0.02 (AEL; Acconeer 2.48)"});
    v.push_back({"pmma", "plastic", hs(2.58, 0.026), "2.58 − j0.026, ITU-R P.2040-3 extrapolated"});
    v.push_back({"ptfe", "plastic", hs(2.05, 0.001), "2.05, tan δ 5e-4 at 70–110 GHz (AEL)"});
    v.push_back({"polycarbonate", "plastic", hs(2.76, 0.0014), "2.76, tan δ 5e-4 (AEL)"});
    v.push_back({"pvc", "plastic", hs(2.71, 0.016), "2.71, tan δ 0.006 (AEL)"});
    v.push_back({"nylon", "plastic", hs(3.0, 0.054), "3.00, tan δ 0.018 (AEL)"});
    v.push_back({"dry_wood", "wood", hs(1.99, 0.113), "1.99 − j0.113, ITU-R P.2040-3 at 60 GHz"});
    v.push_back({"plywood", "wood", hs(2.71, 0.099), "2.71 − j0.099, ITU-R P.2040-3 (extrapolated)"});
    v.push_back({"cardboard", "paper", hs(1.48, 0.027), "1.48 − j0.027, ITU ceiling board as fibre-board proxy"});
    v.push_back({"water", "liquid", material::half_space(medium::water(20.0)),
                 "pure water 20 °C, Liebe 1991 double Debye (≈ 10.9 − j19.7 at 60 GHz)"});
    v.push_back({"ice", "mineral", hs(3.18, 0.0045), "3.18 − j0.0045 at −10 °C (Mätzler 2006); ice is a mineral"});
    v.push_back({"skin", "biological", hs(7.98, 10.9), "7.98 − j10.9, Gabriel 1996 dry skin (extrapolated)"});
    v.push_back({"oil", "liquid", hs(2.33, 0.05), "2.33 (1 MHz, CST), tan δ ~0.02 RECALL"});
    v.push_back({"foam", "foam", hs(1.03, 0.00015), "1.03, tan δ 1.5e-4 (MathWorks catalogue)"});
    return v;
  }();
  return cat;
}

const catalogue_material* find_material(std::string_view name) {
  std::string key;
  key.reserve(name.size());
  for (char ch : name) {
    if (ch == '-' || ch == ' ') ch = '_';
    key.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(ch))));
  }
  for (const auto& m : material_catalogue())
    if (m.name == key) return &m;
  return nullptr;
}

// ---------------------------------------------------------------------------------------------
// Synthesis

namespace {

constexpr double pi = 3.14159265358979323846;
constexpr double c0 = speed_of_light_mps;

// The sampled sweep: sample n is taken at instantaneous frequency f0 + slope·n/fs.
struct sweep {
  double f0 = 0;      // f_adc = f_start + S·adcStartTime
  double slope = 0;   // S, Hz/s
  double fs = 0;
  int n = 0;
  double fc = 0;      // centre of the sampled sweep
  double lambda_c = 0;
  double f_at(int i) const { return f0 + slope * i / fs; }
  double f_last() const { return f_at(std::max(0, n - 1)); }
};

cdouble unit_phasor_cycles(double cycles) {
  // Reduce to one cycle in double before sin/cos: f·τ is hundreds of cycles.
  return std::polar(1.0, 2 * pi * (cycles - std::floor(cycles)));
}

// A tessellated body with its reflection table: Γ is tabulated per 1° incidence bin at M
// frequencies across the sweep and interpolated linearly in both (slab resonances of thin walls
// make Γ vary across the chirp, materials.md §4).
struct body_model {
  std::vector<facet> facets;
  int m = 2;                          // frequency nodes
  std::vector<cdouble> cte, ctm;      // [bin·m + node]: IF coefficient conj(j·Γ)·gain·f/fc
};

constexpr int theta_bins = 91;
// Facets are grouped by path length in bins this wide; inside a bin the residual delay δ enters
// as a first-order term (1 + j2πSδt): |2πSδt| ≤ 0.018 rad over the paper's chirp, error ~1e-4.
constexpr double path_bin_m = 1e-3;

int frequency_nodes(const material& mat, const sweep& sw) {
  if (mat.model == material_model::pec) return 2;
  const double band = std::max(sw.f_last() - sw.f0, 1.0);
  const double t = mat.optical_thickness_m();
  if (t <= 0) return 5;  // half-spaces vary slowly (water's Debye dispersion is smooth)
  // Γ of a slab is periodic in f with period c/(2·Σt√ε); 16 nodes per period keep the
  // linear interpolation within ~2 % of the resonance curve.
  const double period_hz = c0 / (2 * t);
  return std::clamp(static_cast<int>(std::ceil(16 * band / period_hz)) + 1, 5, 129);
}

body_model make_body_model(const body& b, const material& mat, const sweep& sw, double gain) {
  body_model bm;
  bm.facets = tessellate(b, sw.lambda_c / 4);
  bm.m = frequency_nodes(mat, sw);
  bm.cte.resize(static_cast<std::size_t>(theta_bins) * bm.m);
  bm.ctm.resize(bm.cte.size());
  const cdouble j(0, 1);
  for (int node = 0; node < bm.m; ++node) {
    const double f = sw.f0 + (sw.f_last() - sw.f0) * node / (bm.m - 1);
    // PO amplitude ∝ 1/λ (facet_returns uses the centre wavelength): rescale per frequency.
    const double s = gain * f / sw.fc;
    for (int bin = 0; bin < theta_bins; ++bin) {
      const te_tm g = reflection_te_tm(mat, std::min(static_cast<double>(bin), 89.9) * pi / 180.0, f);
      // The IF model of conventions.md §2 carries e^{+j2πfτ}: it is the conjugate of the
      // physical e^{−jkr} phasor, so Γ (and the PO factor j) enter conjugated.
      bm.cte[static_cast<std::size_t>(bin) * bm.m + node] = std::conj(j * g.te) * s;
      bm.ctm[static_cast<std::size_t>(bin) * bm.m + node] = std::conj(j * g.tm) * s;
    }
  }
  return bm;
}

// Adds the noiseless chirp of one body for one TX/RX pair to `out` (N samples).
void add_body_response(std::vector<cdouble>& out, const body_model& bm, const vec3& tx, const vec3& rx,
                       const sweep& sw) {
  const auto rets = facet_returns(bm.facets, tx, rx, sw.lambda_c);
  if (rets.empty()) return;
  double pmin = std::numeric_limits<double>::infinity(), pmax = -pmin;
  for (const auto& r : rets) {
    pmin = std::min(pmin, r.path_m);
    pmax = std::max(pmax, r.path_m);
  }
  const int nb = static_cast<int>((pmax - pmin) / path_bin_m) + 1;
  const int m = bm.m;
  std::vector<cdouble> a(static_cast<std::size_t>(nb) * m), bsum(a.size());
  for (const auto& r : rets) {
    const double tau = r.path_m / c0;
    const int bin = std::min(nb - 1, static_cast<int>((r.path_m - pmin) / path_bin_m));
    const double tau_b = (pmin + (bin + 0.5) * path_bin_m) / c0;
    const cdouble e = unit_phasor_cycles(sw.f0 * tau);
    const cdouble jd(0.0, 2 * pi * sw.slope * (tau - tau_b));
    const double pos = std::clamp(r.theta_rad * 180.0 / pi, 0.0, 90.0);
    const int t0 = std::min(static_cast<int>(pos), theta_bins - 2);
    const double al = pos - t0;
    const double w00 = r.weight * r.cos2_phi * (1 - al), w01 = r.weight * r.cos2_phi * al;
    const double w10 = r.weight * (1 - r.cos2_phi) * (1 - al), w11 = r.weight * (1 - r.cos2_phi) * al;
    const cdouble* te0 = &bm.cte[static_cast<std::size_t>(t0) * m];
    const cdouble* te1 = te0 + m;
    const cdouble* tm0 = &bm.ctm[static_cast<std::size_t>(t0) * m];
    const cdouble* tm1 = tm0 + m;
    cdouble* ab = &a[static_cast<std::size_t>(bin) * m];
    cdouble* bb = &bsum[static_cast<std::size_t>(bin) * m];
    for (int k = 0; k < m; ++k) {
      const cdouble ce = (w00 * te0[k] + w01 * te1[k] + w10 * tm0[k] + w11 * tm1[k]) * e;
      ab[k] += ce;
      bb[k] += ce * jd;
    }
  }
  // Per-sample position among the frequency nodes.
  const int n = sw.n;
  std::vector<int> node(n);
  std::vector<double> frac(n);
  for (int i = 0; i < n; ++i) {
    const double u = n > 1 ? static_cast<double>(i) * (m - 1) / (n - 1) : 0.0;
    node[i] = std::min(static_cast<int>(u), m - 2);
    frac[i] = u - node[i];
  }
  for (int bin = 0; bin < nb; ++bin) {
    const cdouble* ab = &a[static_cast<std::size_t>(bin) * m];
    const cdouble* bb = &bsum[static_cast<std::size_t>(bin) * m];
    bool any = false;
    for (int k = 0; k < m && !any; ++k) any = ab[k] != cdouble(0);
    if (!any) continue;
    const double tau_b = (pmin + (bin + 0.5) * path_bin_m) / c0;
    // Phasor recurrence for e^{j2πSτ_b·t_n} instead of one exp per sample.
    const cdouble step = unit_phasor_cycles(sw.slope * tau_b / sw.fs);
    cdouble p(1.0, 0.0);
    for (int i = 0; i < n; ++i) {
      const int k = node[i];
      const double fr = frac[i];
      const double t = i / sw.fs;
      const cdouble val = (1 - fr) * ab[k] + fr * ab[k + 1] + t * ((1 - fr) * bb[k] + fr * bb[k + 1]);
      out[i] += p * val;
      p *= step;
    }
  }
}

void add_point_response(std::vector<cdouble>& out, const clutter_point& cp, const vec3& tx, const vec3& rx,
                        const sweep& sw, double gain) {
  auto dist = [](const vec3& a, const vec3& b) { return std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]); };
  const double rt = dist(cp.position_m, tx), rr = dist(cp.position_m, rx);
  // Radar equation in field form: |E| = √σ/(r_t·r_r) (σ = R⁴|E|², file comment of physical_optics.hpp).
  const double amp = gain * std::sqrt(cp.rcs_m2) / (rt * rr);
  const double tau = (rt + rr) / c0;
  cdouble p = amp * unit_phasor_cycles(sw.f0 * tau);
  const cdouble step = unit_phasor_cycles(sw.slope * tau / sw.fs);
  for (int i = 0; i < sw.n; ++i) {
    out[i] += p;
    p *= step;
  }
}

// xoshiro256** with splitmix64 seeding and Box–Muller: a fixed, documented generator so that a
// seed gives the same capture on every platform (std::normal_distribution is not specified).
class noise_source {
 public:
  explicit noise_source(std::uint64_t seed) {
    std::uint64_t x = seed;
    for (auto& s : s_) {
      x += 0x9E3779B97F4A7C15ull;
      std::uint64_t z = x;
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
      s = z ^ (z >> 31);
    }
  }
  // One complex sample with independent N(0, σ²) parts.
  cdouble complex_normal(double sigma) {
    const double u1 = (static_cast<double>(next() >> 11) + 1.0) * 0x1.0p-53;  // (0, 1]
    const double u2 = static_cast<double>(next() >> 11) * 0x1.0p-53;          // [0, 1)
    const double r = sigma * std::sqrt(-2.0 * std::log(u1));
    return std::polar(r, 2 * pi * u2);
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t next() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  std::array<std::uint64_t, 4> s_{};
};

bool finite3(const vec3& v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }

std::string object_label(const scene& s, std::size_t i) {
  std::ostringstream os;
  os << "scene.objects[" << i << "]";
  if (!s.objects[i].name.empty()) os << " (" << s.objects[i].name << ")";
  return os.str();
}

result<void> validate_medium(const medium& m, const std::string& where) {
  if (m.debye_water) {
    if (!std::isfinite(m.temperature_c) || m.temperature_c < 0 || m.temperature_c > 100)
      return fail(error_kind::invalid_argument, where + ": water temperature must be in [0, 100] °C");
    return {};
  }
  if (!std::isfinite(m.eps.real()) || !std::isfinite(m.eps.imag()) || m.eps.real() < 1.0 || m.eps.imag() > 0) {
    std::ostringstream os;
    os << where << ": permittivity must have ε′ ≥ 1 and ε″ ≥ 0 (ε = ε′ − jε″; got " << m.eps.real()
       << (m.eps.imag() < 0 ? " − j" : " + j") << std::fabs(m.eps.imag()) << ")";
    return fail(error_kind::invalid_argument, os.str());
  }
  return {};
}

result<void> validate_scene(const scene& s) {
  if (s.frames < 1 || s.frames > 100000)
    return fail(error_kind::invalid_argument, "scene.frames must be in [1, 100000] (got " + std::to_string(s.frames) + ")");
  if (!std::isfinite(s.noise_std_counts) || s.noise_std_counts < 0)
    return fail(error_kind::invalid_argument, "scene.noise_std_counts must be a finite number ≥ 0");
  if (!std::isfinite(s.system_gain) || s.system_gain <= 0)
    return fail(error_kind::invalid_argument, "scene.system_gain must be a finite number > 0");
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    const auto& o = s.objects[i];
    const std::string where = object_label(s, i);
    if (auto g = validate(o.shape.shape); !g) return fail(error_kind::invalid_argument, where + ": " + g.error().message);
    if (!finite3(o.shape.centre_m) || !std::isfinite(o.shape.yaw_deg))
      return fail(error_kind::invalid_argument, where + ": position must be finite");
    if (!std::isfinite(o.velocity_mps) || std::fabs(o.velocity_mps) > 100)
      return fail(error_kind::invalid_argument, where + ": velocity_mps must be within ±100 m/s");
    if (front_range_m(o.shape) < 1e-2)
      return fail(error_kind::invalid_argument, where + ": the body reaches within 1 cm of the radar (front range " +
                                                    std::to_string(front_range_m(o.shape)) + " m)");
    switch (o.mat.model) {
      case material_model::pec: break;
      case material_model::half_space:
        if (auto r = validate_medium(o.mat.bulk, where + ".material"); !r) return r;
        break;
      case material_model::layered:
        for (std::size_t l = 0; l < o.mat.layers.size(); ++l) {
          const auto& layer = o.mat.layers[l];
          const std::string lw = where + ".wall.layers[" + std::to_string(l) + "]";
          if (!std::isfinite(layer.thickness_m) || layer.thickness_m <= 0 || layer.thickness_m > 1.0)
            return fail(error_kind::invalid_argument, lw + ": thickness_m must be in (0, 1] m");
          if (auto r = validate_medium(layer.m, lw); !r) return r;
        }
        if (auto r = validate_medium(o.mat.backing, where + ".wall.fill"); !r) return r;
        break;
    }
  }
  for (std::size_t i = 0; i < s.clutter.size(); ++i) {
    const auto& c = s.clutter[i];
    const std::string where = "scene.clutter[" + std::to_string(i) + "]";
    if (!finite3(c.position_m) || std::hypot(c.position_m[0], c.position_m[1], c.position_m[2]) < 1e-2)
      return fail(error_kind::invalid_argument, where + ": position_m must be finite and at least 1 cm from the radar");
    if (!std::isfinite(c.rcs_m2) || c.rcs_m2 < 0)
      return fail(error_kind::invalid_argument, where + ": rcs_m2 must be a finite number ≥ 0");
  }
  return {};
}

// Element position in metres (conventions.md §1: (x, z) in units of d, y = 0).
vec3 element(const std::array<double, 2>& xz, double d) { return {xz[0] * d, 0.0, xz[1] * d}; }

body moved(const body& b, double displacement_m) {
  body out = b;
  const double r = std::hypot(b.centre_m[0], b.centre_m[1], b.centre_m[2]);
  for (int i = 0; i < 3; ++i) out.centre_m[i] += displacement_m * b.centre_m[i] / r;
  return out;
}

}  // namespace

object_truth compute_truth(const scene_object& obj, double wavelength_m, double f_lo_hz, double f_hi_hz,
                           double system_gain, std::span<const channel_elements> channels) {
  object_truth t;
  t.name = obj.name;
  t.material = obj.material_name;
  t.category = obj.category;
  t.geometry = obj.shape.shape;
  t.centre_m = obj.shape.centre_m;
  const auto& c = obj.shape.centre_m;
  t.range_m = front_range_m(obj.shape);
  t.angle_deg = std::atan2(c[0], c[1]) * 180.0 / pi;
  t.elevation_deg = std::atan2(c[2], std::hypot(c[0], c[1])) * 180.0 / pi;
  const bool flat = obj.shape.shape.shape == shape_kind::plate || obj.shape.shape.shape == shape_kind::box;
  t.incidence_deg = flat ? std::fabs(t.angle_deg - obj.shape.yaw_deg) : 0.0;
  t.velocity_mps = obj.velocity_mps;
  t.sigma_pec_m2 = effective_rcs_m2(obj.shape, material::pec(), wavelength_m, channels);
  t.rcs_m2 = obj.mat.model == material_model::pec ? t.sigma_pec_m2 : effective_rcs_m2(obj.shape, obj.mat, wavelength_m, channels);
  constexpr int band_points = 5;
  double band = 0;
  for (int i = 0; i < band_points; ++i) {
    const double f = f_lo_hz + (f_hi_hz - f_lo_hz) * i / (band_points - 1);
    band += effective_rcs_m2(obj.shape, obj.mat, c0 / f, channels);
  }
  t.rcs_band_mean_m2 = band / band_points;
  t.fresnel_coefficient = t.sigma_pec_m2 > 0 ? std::sqrt(t.rcs_m2 / t.sigma_pec_m2) : 0.0;
  const double fc = c0 / wavelength_m;
  t.material_gamma0 = std::abs(reflection_te_tm(obj.mat, 0.0, fc).te);
  if (obj.mat.model != material_model::pec) t.relative_permittivity = obj.mat.surface_eps_real(fc);
  if (t.fresnel_coefficient < 0.999) {
    const double g = t.fresnel_coefficient;
    t.apparent_permittivity = std::pow((1 + g) / (1 - g), 2);  // paper eq. 16, lossless inversion
  }
  t.expected_amplitude_counts = t.range_m > 0 ? system_gain * std::sqrt(t.rcs_m2) / (t.range_m * t.range_m) : 0.0;
  return t;
}

result<simulation> simulate(const radar_config& cfg, const scene& s) {
  const auto start = std::chrono::steady_clock::now();
  const auto& d = cfg.derived;
  if (!d.complex_samples || cfg.adcbuf_real != 0)
    return fail(error_kind::invalid_config, cfg.source + ": the simulator writes complex samples only (adcCfg/adcbufCfg select real)");
  if (d.num_samples < 1 || d.num_loops < 1 || d.num_virtual < 1 || cfg.channels.size() != static_cast<std::size_t>(d.num_virtual) ||
      !(d.sample_rate_hz > 0) || !(d.slope_hz_per_s != 0) || !(d.wavelength_m > 0))
    return fail(error_kind::invalid_config, cfg.source + ": radar config lacks derived chirp parameters");
  if (auto v = validate_scene(s); !v) return tl::unexpected(v.error());
  const double cube_bytes = static_cast<double>(s.frames) * d.num_loops * d.num_virtual * d.num_samples * sizeof(cfloat);
  if (cube_bytes > 2.0 * 1024 * 1024 * 1024)
    return fail(error_kind::invalid_argument, "scene.frames: the cube would need " + std::to_string(cube_bytes / 1e9) +
                                                  " GB; simulate fewer frames");

  sweep sw;
  sw.f0 = d.adc_start_freq_hz;
  sw.slope = d.slope_hz_per_s;
  sw.fs = d.sample_rate_hz;
  sw.n = d.num_samples;
  sw.fc = d.centre_freq_hz > 0 ? d.centre_freq_hz : c0 / d.wavelength_m;
  sw.lambda_c = c0 / sw.fc;

  const double spacing = cfg.antenna.spacing_m;
  std::array<vec3, 3> tx_pos;
  std::array<vec3, 4> rx_pos;
  for (int i = 0; i < 3; ++i) tx_pos[i] = element(cfg.antenna.tx_xz[i], spacing);
  for (int i = 0; i < 4; ++i) rx_pos[i] = element(cfg.antenna.rx_xz[i], spacing);
  const int nv = d.num_virtual, n = d.num_samples;
  for (const auto& ch : cfg.channels) {
    if (ch.rx < 0 || ch.rx > 3 || ch.tx_mask <= 0 || ch.tx_mask > 7)
      return fail(error_kind::invalid_config, cfg.source + ": virtual channel with TX mask " + std::to_string(ch.tx_mask) +
                                                  " / RX " + std::to_string(ch.rx) + " is outside the 3 TX × 4 RX board");
  }

  // Noiseless chirp per virtual channel for a set of bodies: each TX of the slot's mask adds its
  // field (several TX in one slot = sum of their fields).
  auto channel_templates = [&](const std::vector<const body_model*>& bodies, const std::vector<clutter_point>& points) {
    std::vector<std::vector<cdouble>> tmpl(nv, std::vector<cdouble>(n));
    std::array<std::array<int, 4>, 3> done{};  // pair → channel whose template holds it, +1
    for (int v = 0; v < nv; ++v) {
      const auto& ch = cfg.channels[v];
      for (int t = 0; t < 3; ++t) {
        if (!(ch.tx_mask & (1 << t))) continue;
        auto& out = tmpl[v];
        if (ch.tx_mask == (1 << t) && done[t][ch.rx]) {  // same single-TX pair seen before
          const auto& src = tmpl[done[t][ch.rx] - 1];
          for (int i = 0; i < n; ++i) out[i] += src[i];
          continue;
        }
        for (const auto* bm : bodies) add_body_response(out, *bm, tx_pos[t], rx_pos[ch.rx], sw);
        for (const auto& cp : points) add_point_response(out, cp, tx_pos[t], rx_pos[ch.rx], sw, s.system_gain);
        if (ch.tx_mask == (1 << t)) done[t][ch.rx] = v + 1;
      }
    }
    return tmpl;
  };

  std::vector<body_model> static_models;
  std::vector<std::size_t> moving;
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    const auto& o = s.objects[i];
    if (o.velocity_mps == 0.0)
      static_models.push_back(make_body_model(o.shape, o.mat, sw, s.system_gain));
    else
      moving.push_back(i);
  }
  std::vector<const body_model*> static_ptrs;
  for (const auto& bm : static_models) static_ptrs.push_back(&bm);
  const auto static_tmpl = channel_templates(static_ptrs, s.clutter);

  simulation sim;
  sim.cube = radar_cube(s.frames, d.num_loops, nv, n);
  noise_source noise(s.seed);
  const double frame_period_s = cfg.frame.periodicity_ms * 1e-3;
  const double tc = d.chirp_period_s;
  const int nc = d.num_slots;
  std::vector<cdouble> chirp(n);
  std::vector<std::vector<std::vector<cdouble>>> moving_tmpl(moving.size());

  for (int f = 0; f < s.frames; ++f) {
    const double t_frame = f * frame_period_s;
    // Moving bodies: re-placed at the frame start (a 1 m/s target moves 10 cm per 100 ms frame,
    // more than a range bin); within the frame their motion is the exact delay shift below.
    for (std::size_t mi = 0; mi < moving.size(); ++mi) {
      const auto& o = s.objects[moving[mi]];
      const body_model bm = make_body_model(moved(o.shape, o.velocity_mps * t_frame), o.mat, sw, s.system_gain);
      moving_tmpl[mi] = channel_templates({&bm}, {});
    }
    for (int l = 0; l < d.num_loops; ++l) {
      for (int v = 0; v < nv; ++v) {
        const auto& st = static_tmpl[v];
        std::copy(st.begin(), st.end(), chirp.begin());
        const double dt = (static_cast<double>(l) * nc + cfg.channels[v].slot) * tc;
        for (std::size_t mi = 0; mi < moving.size(); ++mi) {
          // Delay grows by 2vΔt/c: H(f)·e^{j2πf·Δτ} per sample (Doppler 4πvΔt/λ plus the tiny
          // beat-frequency shift), conventions.md §2 sign: receding → increasing phase.
          const double dtau = 2 * s.objects[moving[mi]].velocity_mps * dt / c0;
          cdouble p = unit_phasor_cycles(sw.f0 * dtau);
          const cdouble step = unit_phasor_cycles(sw.slope * dtau / sw.fs);
          const auto& mt = moving_tmpl[mi][v];
          for (int i = 0; i < n; ++i) {
            chirp[i] += mt[i] * p;
            p *= step;
          }
        }
        cfloat* out = &sim.cube.at(f, l, v, 0);
        if (s.noise_std_counts > 0) {
          for (int i = 0; i < n; ++i) {
            const cdouble x = chirp[i] + noise.complex_normal(s.noise_std_counts);
            out[i] = cfloat(static_cast<float>(x.real()), static_cast<float>(x.imag()));
          }
        } else {
          for (int i = 0; i < n; ++i) out[i] = cfloat(static_cast<float>(chirp[i].real()), static_cast<float>(chirp[i].imag()));
        }
      }
    }
  }

  const auto array = array_channels(cfg);
  for (const auto& o : s.objects)
    sim.truth.push_back(compute_truth(o, sw.lambda_c, sw.f0, sw.f_last(), s.system_gain, array));
  sim.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return sim;
}

}  // namespace llmaterial::dsp
