#include "llmaterial/dsp/physical_optics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "llmaterial/dsp/radar_config.hpp"

namespace llmaterial::dsp {

namespace {

constexpr double pi = 3.14159265358979323846;
constexpr double deg = pi / 180.0;

vec3 add(const vec3& a, const vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
vec3 sub(const vec3& a, const vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
vec3 scale(const vec3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double dot(const vec3& a, const vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
vec3 cross(const vec3& a, const vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double norm(const vec3& a) { return std::sqrt(dot(a, a)); }

double sinc(double x) { return std::fabs(x) < 1e-8 ? 1.0 : std::sin(x) / x; }

// Local body frame → radar frame for plates and boxes: a rotation about +z that takes the local
// front normal (0, −1, 0) to (−sin yaw, −cos yaw, 0).
struct yaw_rotation {
  double c = 1, s = 0;
  explicit yaw_rotation(double yaw_deg) : c(std::cos(yaw_deg * deg)), s(std::sin(yaw_deg * deg)) {}
  vec3 to_world(const vec3& v) const { return {v[0] * c + v[1] * s, -v[0] * s + v[1] * c, v[2]}; }
  vec3 to_local(const vec3& v) const { return {v[0] * c - v[1] * s, v[0] * s + v[1] * c, v[2]}; }
};

int cells(double length_m, double max_facet_m) {
  return std::max(1, static_cast<int>(std::ceil(length_m / max_facet_m - 1e-9)));
}

// A rectangle of size w (along u) × h (along v) centred at `centre`, facing `normal`.
template <class Emit>
void add_rectangle(Emit& out, const vec3& centre, const vec3& u, const vec3& v,
                   const vec3& normal, double w, double h, double max_facet_m) {
  const int nu = cells(w, max_facet_m), nv = cells(h, max_facet_m);
  const double du = w / nu, dv = h / nv;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      facet f;
      const double a = -w / 2 + (i + 0.5) * du, b = -h / 2 + (j + 0.5) * dv;
      f.centre_m = add(centre, add(scale(u, a), scale(v, b)));
      f.normal = normal;
      f.axis_u = u;
      f.axis_v = v;
      f.extent_u_m = du;
      f.extent_v_m = dv;
      f.area_m2 = du * dv;
      out(f);
    }
  }
}

template <class Emit>
void tessellate_sphere(Emit& out, const vec3& c, double a, double max_facet_m) {
  // Latitude bands about the vertical axis: the radar sits near the equator, where the facets
  // are the most regular; areas are the exact spherical-zone areas.
  const int nt = std::max(8, cells(pi * a, max_facet_m));
  for (int i = 0; i < nt; ++i) {
    const double t1 = pi * i / nt, t2 = pi * (i + 1) / nt, tm = 0.5 * (t1 + t2);
    const double ring = a * std::sin(tm);
    const int np = std::max(4, cells(2 * pi * ring, max_facet_m));
    const double zone = a * a * (std::cos(t1) - std::cos(t2)) * (2 * pi / np);
    for (int j = 0; j < np; ++j) {
      const double p = 2 * pi * (j + 0.5) / np;
      facet f;
      f.normal = {std::sin(tm) * std::cos(p), std::sin(tm) * std::sin(p), std::cos(tm)};
      f.centre_m = add(c, scale(f.normal, a));
      f.axis_u = {-std::sin(p), std::cos(p), 0.0};
      f.axis_v = {std::cos(tm) * std::cos(p), std::cos(tm) * std::sin(p), -std::sin(tm)};
      f.extent_u_m = ring * 2 * pi / np;
      f.extent_v_m = a * (t2 - t1);
      f.area_m2 = zone;
      out(f);
    }
  }
}

template <class Emit>
void add_disc(Emit& out, const vec3& centre, double a, double nz, double max_facet_m) {
  const int nr = cells(a, max_facet_m);
  for (int i = 0; i < nr; ++i) {
    const double r1 = a * i / nr, r2 = a * (i + 1) / nr, rm = 0.5 * (r1 + r2);
    const int np = std::max(3, cells(2 * pi * rm, max_facet_m));
    const double area = pi * (r2 * r2 - r1 * r1) / np;
    for (int j = 0; j < np; ++j) {
      const double p = 2 * pi * (j + 0.5) / np;
      facet f;
      f.centre_m = add(centre, {rm * std::cos(p), rm * std::sin(p), 0.0});
      f.normal = {0.0, 0.0, nz};
      f.axis_u = {-std::sin(p), std::cos(p), 0.0};
      f.axis_v = {std::cos(p), std::sin(p), 0.0};
      f.extent_u_m = rm * 2 * pi / np;
      f.extent_v_m = r2 - r1;
      f.area_m2 = area;
      out(f);
    }
  }
}

template <class Emit>
void tessellate_cylinder(Emit& out, const vec3& c, double a, double h, double max_facet_m) {
  const int np = std::max(8, cells(2 * pi * a, max_facet_m));
  const int nz = cells(h, max_facet_m);
  const double dz = h / nz;
  for (int j = 0; j < np; ++j) {
    const double p = 2 * pi * (j + 0.5) / np;
    const vec3 n{std::cos(p), std::sin(p), 0.0};
    for (int i = 0; i < nz; ++i) {
      facet f;
      f.normal = n;
      f.centre_m = add(c, {a * n[0], a * n[1], -h / 2 + (i + 0.5) * dz});
      f.axis_u = {-n[1], n[0], 0.0};
      f.axis_v = {0.0, 0.0, 1.0};
      f.extent_u_m = a * 2 * pi / np;
      f.extent_v_m = dz;
      f.area_m2 = f.extent_u_m * dz;
      out(f);
    }
  }
  add_disc(out, add(c, {0, 0, h / 2}), a, +1.0, max_facet_m);
  add_disc(out, add(c, {0, 0, -h / 2}), a, -1.0, max_facet_m);
}

template <class Emit>
void tessellate_box(Emit& out, const body& b, double w, double h, double d, double max_facet_m) {
  const yaw_rotation rot(b.yaw_deg);
  const vec3 x = rot.to_world({1, 0, 0}), y = rot.to_world({0, 1, 0}), z{0, 0, 1};
  const vec3& c = b.centre_m;
  // A plate is a box of zero depth: its two faces coincide, the back one is lit only from behind.
  add_rectangle(out, add(c, scale(y, -d / 2)), x, z, scale(y, -1), w, h, max_facet_m);
  add_rectangle(out, add(c, scale(y, d / 2)), x, z, y, w, h, max_facet_m);
  if (d <= 0) return;
  add_rectangle(out, add(c, scale(x, -w / 2)), y, z, scale(x, -1), d, h, max_facet_m);
  add_rectangle(out, add(c, scale(x, w / 2)), y, z, x, d, h, max_facet_m);
  add_rectangle(out, add(c, scale(z, -h / 2)), x, y, scale(z, -1), w, d, max_facet_m);
  add_rectangle(out, add(c, scale(z, h / 2)), x, y, z, w, d, max_facet_m);
}

// Fresnel sign conventions differ for TM (paper eq. 8 gives +Γ₀ at ψ = 0 where TE gives −Γ₀).
// Probe the functions once instead of assuming which convention fresnel.cpp follows.
bool tm_needs_flip_half_space() {
  static const bool flip = [] {
    const cdouble te = fresnel_half_space({4.0, 0.0}, 0.0, polarization::te);
    const cdouble tm = fresnel_half_space({4.0, 0.0}, 0.0, polarization::tm);
    return te.real() * tm.real() < 0.0;
  }();
  return flip;
}
bool tm_needs_flip_multilayer() {
  static const bool flip = [] {
    const cdouble te = multilayer_reflection({}, {4.0, 0.0}, 0.0, 60e9, polarization::te);
    const cdouble tm = multilayer_reflection({}, {4.0, 0.0}, 0.0, 60e9, polarization::tm);
    return te.real() * tm.real() < 0.0;
  }();
  return flip;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Materials

cdouble medium::permittivity(double freq_hz) const {
  return debye_water ? water_permittivity(freq_hz, temperature_c) : eps;
}

material material::half_space(const medium& m) {
  material out;
  out.model = material_model::half_space;
  out.bulk = m;
  return out;
}

material material::wall(const medium& w, double thickness_m, const medium& backing) {
  material out;
  out.model = material_model::layered;
  out.layers.push_back({w, thickness_m});
  out.backing = backing;
  return out;
}

double material::surface_eps_real(double freq_hz) const {
  switch (model) {
    case material_model::pec: return 0.0;
    case material_model::half_space: return bulk.permittivity(freq_hz).real();
    case material_model::layered:
      return (layers.empty() ? backing : layers.front().m).permittivity(freq_hz).real();
  }
  return 0.0;
}

double material::optical_thickness_m() const {
  if (model != material_model::layered) return 0.0;
  double t = 0.0;
  for (const auto& l : layers) t += l.thickness_m * std::sqrt(l.m.permittivity(61e9)).real();
  return t;
}

te_tm reflection_te_tm(const material& mat, double theta_rad, double freq_hz) {
  switch (mat.model) {
    case material_model::pec: return {-1.0, -1.0};
    case material_model::half_space: {
      const cdouble eps = mat.bulk.permittivity(freq_hz);
      const cdouble te = fresnel_half_space(eps, theta_rad, polarization::te);
      const cdouble tm = fresnel_half_space(eps, theta_rad, polarization::tm);
      return {te, tm_needs_flip_half_space() ? -tm : tm};
    }
    case material_model::layered: {
      std::vector<layer> ls;
      ls.reserve(mat.layers.size());
      for (const auto& l : mat.layers) ls.push_back({l.m.permittivity(freq_hz), l.thickness_m});
      const cdouble back = mat.backing.permittivity(freq_hz);
      const cdouble te = multilayer_reflection(ls, back, theta_rad, freq_hz, polarization::te);
      const cdouble tm = multilayer_reflection(ls, back, theta_rad, freq_hz, polarization::tm);
      return {te, tm_needs_flip_multilayer() ? -tm : tm};
    }
  }
  return {-1.0, -1.0};
}

cdouble reflection_co(const material& mat, double theta_rad, double cos2_phi, double freq_hz) {
  const te_tm g = reflection_te_tm(mat, theta_rad, freq_hz);
  return g.te * cos2_phi + g.tm * (1.0 - cos2_phi);
}

// ---------------------------------------------------------------------------------------------
// Geometry

namespace {
template <class Emit>
void tessellate_into(const body& b, double max_facet_m, Emit& out) {
  const auto& g = b.shape;
  switch (g.shape) {
    case shape_kind::sphere: tessellate_sphere(out, b.centre_m, g.radius_m, max_facet_m); break;
    case shape_kind::cylinder: tessellate_cylinder(out, b.centre_m, g.radius_m, g.height_m, max_facet_m); break;
    case shape_kind::plate: tessellate_box(out, b, g.width_m, g.height_m, 0.0, max_facet_m); break;
    case shape_kind::box: tessellate_box(out, b, g.width_m, g.height_m, g.depth_m, max_facet_m); break;
  }
}
}  // namespace

std::vector<facet> tessellate(const body& b, double max_facet_m) {
  if (!std::isfinite(max_facet_m) || max_facet_m <= 0) max_facet_m = 1e-3;
  // Count first: growing a multi-megabyte vector by doubling costs more (fresh pages every time)
  // than generating the facets twice.
  std::size_t n = 0;
  auto count = [&n](const facet&) { ++n; };
  tessellate_into(b, max_facet_m, count);
  std::vector<facet> out;
  out.reserve(n);
  auto push = [&out](const facet& f) { out.push_back(f); };
  tessellate_into(b, max_facet_m, push);
  return out;
}

vec3 nearest_point(const body& b, const vec3& from) {
  const auto& g = b.shape;
  const vec3 rel = sub(from, b.centre_m);
  switch (g.shape) {
    case shape_kind::sphere: {
      const double r = norm(rel);
      if (r <= g.radius_m) return from;
      return add(b.centre_m, scale(rel, g.radius_m / r));
    }
    case shape_kind::cylinder: {
      const double rho = std::hypot(rel[0], rel[1]);
      vec3 p = rel;
      if (rho > g.radius_m) {
        p[0] *= g.radius_m / rho;
        p[1] *= g.radius_m / rho;
      }
      p[2] = std::clamp(rel[2], -g.height_m / 2, g.height_m / 2);
      return add(b.centre_m, p);
    }
    case shape_kind::plate:
    case shape_kind::box: {
      const yaw_rotation rot(b.yaw_deg);
      vec3 p = rot.to_local(rel);
      const double half_d = g.shape == shape_kind::box ? g.depth_m / 2 : 0.0;
      p[0] = std::clamp(p[0], -g.width_m / 2, g.width_m / 2);
      p[1] = std::clamp(p[1], -half_d, half_d);
      p[2] = std::clamp(p[2], -g.height_m / 2, g.height_m / 2);
      return add(b.centre_m, rot.to_world(p));
    }
  }
  return b.centre_m;
}

double front_range_m(const body& b) { return norm(nearest_point(b)); }

body place_for_measurement(const geometry_hint& hint, double front_range, double azimuth_deg,
                           double centre_z_m, double yaw_deg) {
  body b;
  b.shape = hint;
  b.yaw_deg = yaw_deg;
  const vec3 u{std::sin(azimuth_deg * deg), std::cos(azimuth_deg * deg), 0.0};
  auto at = [&](double d) {
    b.centre_m = {d * u[0], d * u[1], centre_z_m};
    return front_range_m(b);
  };
  // The distance from the origin to a convex body slid along a ray is convex in the slide and
  // smallest where the body straddles the origin, hence monotone here: bisection is safe.
  const double half_diag = 0.5 * std::sqrt(4 * hint.radius_m * hint.radius_m + hint.width_m * hint.width_m +
                                            hint.height_m * hint.height_m + hint.depth_m * hint.depth_m);
  double lo = 0.0, hi = std::max(front_range, 0.0) + half_diag + 1e-6;
  if (at(lo) >= front_range) return b;  // already at least that far (a raised body); keep it closest
  for (int i = 0; i < 80; ++i) {
    const double mid = 0.5 * (lo + hi);
    (at(mid) < front_range ? lo : hi) = mid;
  }
  at(0.5 * (lo + hi));
  return b;
}

// ---------------------------------------------------------------------------------------------
// Physical optics

namespace {

// Return of one facet for one TX/RX pair; false when the facet is not lit from both ends.
struct return_context {
  vec3 tx, rx;
  double k = 0, pref = 0;
  return_context(const vec3& t, const vec3& r, double wavelength_m)
      : tx(t), rx(r), k(2 * pi / wavelength_m),
        // PO radiation integral (materials.md §6): E_s = (j/λ)·∫Γ(n·û)e^{−jk(r_t+r_r)}/(r_t r_r) dA
        // for a unit source; j/λ makes a flat mirror return exactly the image-source field
        // Γ·e^{−2jkR}/(2R). The extra √(4π) turns the field into "√σ per R²".
        pref(std::sqrt(4 * pi) / wavelength_m) {}
};

bool facet_return_of(const facet& f, const return_context& ctx, facet_return& r) {
  const vec3 dt = sub(f.centre_m, ctx.tx), dr = sub(f.centre_m, ctx.rx);
  const double rt = norm(dt), rr = norm(dr);
  if (!(rt > 0) || !(rr > 0)) return false;
  const vec3 et = scale(dt, 1 / rt), er = scale(dr, 1 / rr);  // radar → facet
  if (dot(f.normal, et) >= 0 || dot(f.normal, er) >= 0) return false;  // not lit from both ends
  const vec3 sum = add(et, er);
  const vec3 inc = scale(sum, 1 / norm(sum));  // bisector, radar → facet
  const double cos_th = std::min(1.0, -dot(f.normal, inc));
  // Linear phase across the facet, e^{−jk(ê_t+ê_r)·s}: its integral over the facet is the area
  // times one sinc per axis, which keeps λ/4 facets accurate away from the specular point.
  const double su = sinc(0.5 * ctx.k * dot(sum, f.axis_u) * f.extent_u_m);
  const double sv = sinc(0.5 * ctx.k * dot(sum, f.axis_v) * f.extent_v_m);
  r.path_m = rt + rr;
  r.weight = ctx.pref * cos_th * f.area_m2 * su * sv / (rt * rr);
  r.theta_rad = std::acos(cos_th);
  r.cos2_phi = 1.0;
  // Vertical polarisation: E along the part of +z transverse to the incidence direction; its
  // projection on the TE direction n × ê sets the TE/TM mix (materials.md §0 caveat).
  const vec3 zhat{0, 0, 1};
  const vec3 e_inc = sub(zhat, scale(inc, dot(zhat, inc)));
  const vec3 te_dir = cross(f.normal, inc);
  const double ne = norm(e_inc), nt = norm(te_dir);
  if (ne > 1e-9 && nt > 1e-9) {
    const double c = dot(e_inc, te_dir) / (ne * nt);
    r.cos2_phi = c * c;
  }
  return true;
}

// Γ depends on a facet only through (θ, φ): the geometry is summed per 1° incidence bin (weights
// split linearly between neighbouring bins = linear interpolation of Γ in θ), and Γ is applied
// once per bin instead of once per facet.
struct field_accumulator {
  static constexpr int bins = 91;
  double k = 0;
  bool pec = false;
  cdouble pec_sum{0, 0};
  std::array<cdouble, bins> s_te{}, s_tm{};

  void add(const facet_return& r) {
    const cdouble g = r.weight * std::polar(1.0, -k * r.path_m);
    if (pec) {
      pec_sum += g;
      return;
    }
    const double pos = std::clamp(r.theta_rad / deg, 0.0, 90.0);
    const int b0 = std::min(static_cast<int>(pos), bins - 2);
    const double a = pos - b0;
    s_te[b0] += g * (r.cos2_phi * (1 - a));
    s_te[b0 + 1] += g * (r.cos2_phi * a);
    s_tm[b0] += g * ((1 - r.cos2_phi) * (1 - a));
    s_tm[b0 + 1] += g * ((1 - r.cos2_phi) * a);
  }

  cdouble field(const material& mat, double wavelength_m) const {
    const cdouble j(0.0, 1.0);
    if (pec) return -j * pec_sum;  // Γ = −1
    const double f = speed_of_light_mps / wavelength_m;
    cdouble e = 0;
    for (int b = 0; b < bins; ++b) {
      if (s_te[b] == cdouble(0) && s_tm[b] == cdouble(0)) continue;
      const te_tm g = reflection_te_tm(mat, std::min(b * deg, 89.9 * deg), f);
      e += g.te * s_te[b] + g.tm * s_tm[b];
    }
    return j * e;
  }
};

}  // namespace

std::vector<facet_return> facet_returns(std::span<const facet> facets, const vec3& tx_m,
                                        const vec3& rx_m, double wavelength_m) {
  std::vector<facet_return> out;
  out.reserve(facets.size() / 2 + 1);
  const return_context ctx(tx_m, rx_m, wavelength_m);
  facet_return r;
  for (const auto& f : facets)
    if (facet_return_of(f, ctx, r)) out.push_back(r);
  return out;
}

cdouble scattered_field(std::span<const facet> facets, const material& mat, const vec3& tx_m,
                        const vec3& rx_m, double wavelength_m) {
  const return_context ctx(tx_m, rx_m, wavelength_m);
  field_accumulator acc;
  acc.k = ctx.k;
  acc.pec = mat.model == material_model::pec;
  facet_return r;
  for (const auto& f : facets)
    if (facet_return_of(f, ctx, r)) acc.add(r);
  return acc.field(mat, wavelength_m);
}

double effective_rcs_m2(const body& b, const material& mat, double wavelength_m) {
  const double range = front_range_m(b);
  if (!(range > 0) || !(wavelength_m > 0)) return 0.0;
  // Streams the facets instead of storing them: this is called per measurement by the EM
  // estimator, and a 20 cm cylinder has ~35 000 facets (4 MB that would be touched once).
  const return_context ctx({0, 0, 0}, {0, 0, 0}, wavelength_m);
  field_accumulator acc;
  acc.k = ctx.k;
  acc.pec = mat.model == material_model::pec;
  facet_return r;
  auto emit = [&](const facet& f) {
    if (facet_return_of(f, ctx, r)) acc.add(r);
  };
  tessellate_into(b, wavelength_m / 4, emit);
  const cdouble e = acc.field(mat, wavelength_m);
  return range * range * range * range * std::norm(e);
}

std::vector<channel_elements> array_channels(const radar_config& cfg) {
  const double d = cfg.antenna.spacing_m;
  auto pos = [d](const std::array<double, 2>& xz) { return vec3{xz[0] * d, 0.0, xz[1] * d}; };
  std::vector<channel_elements> out;
  out.reserve(cfg.channels.size());
  for (const auto& ch : cfg.channels) {
    channel_elements e;
    for (int t = 0; t < 3; ++t)
      if (ch.tx_mask & (1 << t)) e.tx_m.push_back(pos(cfg.antenna.tx_xz[static_cast<std::size_t>(t)]));
    e.rx_m = pos(cfg.antenna.rx_xz[static_cast<std::size_t>(std::clamp(ch.rx, 0, 3))]);
    out.push_back(std::move(e));
  }
  return out;
}

double effective_rcs_m2(const body& b, const material& mat, double wavelength_m,
                        std::span<const channel_elements> channels) {
  if (channels.empty()) return effective_rcs_m2(b, mat, wavelength_m);
  const double range = front_range_m(b);
  if (!(range > 0) || !(wavelength_m > 0)) return 0.0;
  const auto facets = tessellate(b, wavelength_m / 4);
  // Identical (TX set, RX) pairs recur when a config repeats a TX in several slots: cache them.
  std::vector<std::pair<const channel_elements*, double>> seen;
  double sum = 0;
  for (const auto& ch : channels) {
    double p = -1;
    for (const auto& [prev, power] : seen) {
      if (prev->tx_m == ch.tx_m && prev->rx_m == ch.rx_m) p = power;
    }
    if (p < 0) {
      cdouble e = 0;
      for (const auto& tx : ch.tx_m) e += scattered_field(facets, mat, tx, ch.rx_m, wavelength_m);
      const double n = static_cast<double>(std::max<std::size_t>(1, ch.tx_m.size()));
      p = std::norm(e) / (n * n);
      seen.emplace_back(&ch, p);
    }
    sum += p;
  }
  return range * range * range * range * sum / static_cast<double>(channels.size());
}

namespace {

// Beamformed (Bartlett) azimuth of per-channel IF values y at virtual positions x, searched around
// `guess_deg`: the grid maximum at 0.01° refined by a parabola.
double bartlett_azimuth_deg(std::span<const cdouble> y, std::span<const double> x, double wavelength_m,
                            double guess_deg) {
  const double k = 2 * pi / wavelength_m;
  auto power = [&](double th_deg) {
    const double u = k * std::sin(th_deg * deg);
    cdouble s = 0;
    for (std::size_t i = 0; i < y.size(); ++i) s += std::polar(1.0, u * x[i]) * y[i];
    return std::norm(s);
  };
  const double step = 0.01;
  double best = -1, best_th = guess_deg;
  for (double th = guess_deg - 3.0; th <= guess_deg + 3.0 + 1e-9; th += step) {
    const double p = power(th);
    if (p > best) best = p, best_th = th;
  }
  const double pm = power(best_th - step), pp = power(best_th + step);
  const double den = pm - 2 * best + pp;
  return den < 0 ? best_th + 0.5 * step * (pm - pp) / den : best_th;
}

}  // namespace

flat_face_pec flat_face_pec_from_azimuth(const geometry_hint& hint, double front_range, double azimuth_deg,
                                         const radar_config& cfg, double window_m) {
  flat_face_pec out;
  const double lambda = cfg.derived.wavelength_m;
  const body b0 = place_for_measurement(hint, front_range, azimuth_deg);
  const auto channels = array_channels(cfg);
  const auto az = cfg.azimuth_channels();
  if (channels.empty() || az.empty() || !(lambda > 0)) {
    out.sigma_pec_m2 = out.sigma_min_m2 = out.sigma_max_m2 = out.naive_sigma_pec_m2 = effective_rcs_m2(b0, material::pec(), lambda);
    return out;
  }
  // A lateral shift s of the body is the opposite shift of every element: tessellate once.
  const auto facets = tessellate(b0, lambda / 4);
  std::vector<double> az_x;
  double phase_centre_x = 0;
  for (int v : az) {
    az_x.push_back(cfg.channels.at(static_cast<std::size_t>(v)).x_m);
    phase_centre_x += 0.5 * az_x.back() / static_cast<double>(az.size());  // mean TX/RX midpoint
  }
  struct sample {
    double s, sigma, theta;
  };
  auto evaluate = [&](double s) {
    std::vector<cdouble> e(channels.size());
    double sum = 0;
    for (std::size_t c = 0; c < channels.size(); ++c) {
      const vec3 rx = {channels[c].rx_m[0] - s, channels[c].rx_m[1], channels[c].rx_m[2]};
      for (const auto& t : channels[c].tx_m)
        e[c] += scattered_field(facets, material::pec(), {t[0] - s, t[1], t[2]}, rx, lambda);
      e[c] /= static_cast<double>(std::max<std::size_t>(1, channels[c].tx_m.size()));
      sum += std::norm(e[c]);
    }
    body b = b0;
    b.centre_m[0] += s;
    const double r = front_range_m(b);
    std::vector<cdouble> y;
    for (int v : az) y.push_back(std::conj(e.at(static_cast<std::size_t>(v))));  // IF convention e^{+j2πfτ}
    return sample{s, r * r * r * r * sum / static_cast<double>(channels.size()),
                  bartlett_azimuth_deg(y, az_x, lambda, azimuth_deg)};
  };
  const double w = window_m > 0 ? window_m : std::clamp(front_range * std::tan(1.0 * deg), 0.010, 0.025);
  out.window_m = w;
  const double step = 0.001;
  const int n = static_cast<int>(std::ceil(w / step));
  std::vector<sample> grid;
  for (int i = -n; i <= n; ++i) grid.push_back(evaluate(i * step));
  const sample& mid = grid[static_cast<std::size_t>(n)];
  out.naive_sigma_pec_m2 = mid.sigma;
  // Azimuth-consistent offsets: crossings of θ_pred(s) − θ_measured between grid points.
  struct candidate {
    double s, sigma;
  };
  std::vector<candidate> cands;
  for (std::size_t i = 0; i + 1 < grid.size(); ++i) {
    const double f0 = grid[i].theta - azimuth_deg, f1 = grid[i + 1].theta - azimuth_deg;
    if (f0 == 0 || (f0 < 0) != (f1 < 0)) {
      const double a = f0 == 0 ? 0.0 : f0 / (f0 - f1);
      cands.push_back({grid[i].s + a * (grid[i + 1].s - grid[i].s),
                       std::exp((1 - a) * std::log(grid[i].sigma) + a * std::log(grid[i + 1].sigma))});
    }
  }
  // Grid offsets within the model's azimuth tolerance count too: where the predicted azimuth
  // only grazes the measured one (a flat stretch, or a small Capon/Bartlett or band-average
  // difference) there is no crossing, but the position is just as consistent.
  constexpr double azimuth_tolerance_deg = 0.05;
  for (const auto& g : grid)
    if (std::fabs(g.theta - azimuth_deg) <= azimuth_tolerance_deg) cands.push_back({g.s, g.sigma});
  out.candidates = static_cast<int>(cands.size());
  if (cands.empty()) {
    // The model does not reproduce the azimuth anywhere in the window (not a face toward −y?):
    // keep the azimuth-ray placement, and the whole window's spread.
    out.sigma_pec_m2 = mid.sigma;
    out.sigma_min_m2 = out.sigma_max_m2 = mid.sigma;
    for (const auto& g : grid) out.sigma_min_m2 = std::min(out.sigma_min_m2, g.sigma), out.sigma_max_m2 = std::max(out.sigma_max_m2, g.sigma);
    return out;
  }
  // The azimuth is measured from the array's phase centre, not the origin: the face's centre
  // lies near the ray drawn from there, i.e. at offset ≈ +phase_centre_x from the origin's ray.
  const candidate* best = &cands.front();
  for (const auto& c : cands)
    if (std::fabs(c.s - phase_centre_x) < std::fabs(best->s - phase_centre_x)) best = &c;
  out.sigma_pec_m2 = best->sigma;
  out.offset_m = best->s;
  out.sigma_min_m2 = out.sigma_max_m2 = best->sigma;
  for (const auto& c : cands) out.sigma_min_m2 = std::min(out.sigma_min_m2, c.sigma), out.sigma_max_m2 = std::max(out.sigma_max_m2, c.sigma);
  return out;
}

}  // namespace llmaterial::dsp
