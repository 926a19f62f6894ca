#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <complex>
#include <vector>

#include "llmaterial/dsp/fresnel.hpp"
#include "llmaterial/dsp/physical_optics.hpp"

using namespace llmaterial::dsp;

namespace {

constexpr double pi = 3.14159265358979323846;
constexpr double c0 = 299792458.0;
// Centre of the paper profile's sampled sweep (formats.md §3.5): 61.24 GHz, λ = 4.895 mm.
constexpr double lambda = c0 / 61.24e9;

double db(double x) { return 10.0 * std::log10(x); }

geometry_hint sphere(double a) { return {shape_kind::sphere, a, 0, 0, 0}; }
geometry_hint cylinder(double a, double h) { return {shape_kind::cylinder, a, h, 0, 0}; }
geometry_hint plate(double w, double h) { return {shape_kind::plate, 0, h, w, 0}; }
geometry_hint box(double w, double h, double d) { return {shape_kind::box, 0, h, w, d}; }

double pec_rcs(const geometry_hint& g, double range_m, double az_deg = 0) {
  return effective_rcs_m2(place_for_measurement(g, range_m, az_deg), material::pec(), lambda);
}

// ∫_{−w/2}^{w/2} e^{−jk x²/R} dx by Simpson's rule on a grid far finer than a Fresnel zone: the
// paraxial PO integral of a flat mirror of width w at range R (independent of the facet model).
std::complex<double> fresnel_strip(double w, double range_m) {
  const double k = 2 * pi / lambda;
  const int n = 20000;
  const double h = w / n;
  std::complex<double> sum = 0;
  for (int i = 0; i <= n; ++i) {
    const double x = -w / 2 + i * h;
    const double wgt = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
    sum += wgt * std::polar(1.0, -k * x * x / range_m);
  }
  return sum * h / 3.0;
}

}  // namespace

TEST(PhysicalOptics, TessellationCoversTheExactSurface) {
  const double a = 0.035, h = 0.2, w = 0.12, d = 0.05;
  struct expect_case {
    geometry_hint g;
    double area;
  };
  const std::vector<expect_case> cases{{sphere(a), 4 * pi * a * a},
                                       {cylinder(a, h), 2 * pi * a * h + 2 * pi * a * a},
                                       {plate(w, h), 2 * w * h},
                                       {box(w, h, d), 2 * (w * h + w * d + h * d)}};
  for (const auto& c : cases) {
    body b;
    b.shape = c.g;
    b.centre_m = {0.1, 0.8, -0.05};
    b.yaw_deg = 25;
    const auto facets = tessellate(b, lambda / 4);
    double area = 0;
    for (const auto& f : facets) {
      area += f.area_m2;
      EXPECT_NEAR(std::hypot(f.normal[0], f.normal[1], f.normal[2]), 1.0, 1e-12);
      EXPECT_NEAR(f.normal[0] * f.axis_u[0] + f.normal[1] * f.axis_u[1] + f.normal[2] * f.axis_u[2], 0.0, 1e-12);
      EXPECT_LE(std::max(f.extent_u_m, f.extent_v_m), lambda / 4 * 1.0001);
    }
    EXPECT_NEAR(area / c.area, 1.0, 1e-9) << to_string(c.g.shape);
  }
}

TEST(PhysicalOptics, PlaceForMeasurementPutsTheFrontAtTheRange) {
  for (const auto& g : {sphere(0.0315), cylinder(0.04, 0.15), plate(0.15, 0.1), box(0.12, 0.08, 0.05)}) {
    for (double az : {-30.0, 0.0, 12.5}) {
      const body b = place_for_measurement(g, 0.8, az);
      EXPECT_NEAR(front_range_m(b), 0.8, 1e-9) << to_string(g.shape) << " az " << az;
      EXPECT_NEAR(std::atan2(b.centre_m[0], b.centre_m[1]) * 180 / pi, az, 1e-9);
      EXPECT_NEAR(b.centre_m[2], 0.0, 1e-12);
      EXPECT_EQ(b.yaw_deg, 0.0);  // plates and boxes face boresight (conventions.md §4)
    }
  }
  const body s = place_for_measurement(sphere(0.0315), 1.0, 0);
  EXPECT_NEAR(s.centre_m[1], 1.0315, 1e-9);
  const body c = place_for_measurement(cylinder(0.04, 0.15), 1.0, 0);
  EXPECT_NEAR(c.centre_m[1], 1.04, 1e-9);  // the centre is the middle of the axis
}

// PO of a sphere oscillates about GO by ~1/(ka) (≈ 0.1 dB at ka ≈ 40) and the faceted shadow
// boundary adds a little; 0.3 dB is well inside "~1 dB" and still catches a factor-of-2 slip.
TEST(PhysicalOptics, SphereApproachesPiASquared) {
  const double a = 0.0315;  // the 63 mm calibration sphere
  for (double r : {5.0, 20.0}) {
    EXPECT_NEAR(db(pec_rcs(sphere(a), r) / (pi * a * a)), 0.0, 0.2) << "R = " << r;
  }
}

TEST(PhysicalOptics, SphereNearFieldFollowsGeometricOptics) {
  // materials.md §6: σ_GO = πa²·(R/(R+a))², e.g. 0.0029 m² at 1 m for the 63 mm sphere.
  const double a = 0.0315;
  for (double r : {0.3, 0.5, 1.0, 2.0}) {
    const double go = pi * a * a * std::pow(r / (r + a), 2);
    EXPECT_NEAR(db(pec_rcs(sphere(a), r) / go), 0.0, 0.3) << "R = " << r;
  }
  EXPECT_NEAR(pec_rcs(sphere(a), 1.0), 0.0029, 0.0002);
}

TEST(PhysicalOptics, FarFieldPlateIsFourPiASquaredOverLambdaSquared) {
  // 5 × 5 cm at 50 m: 2D²/λ ≈ 2 m, so deep in the far field; the facet sum is exact up to the
  // sinc model, hence the tight 0.1 dB.
  const double area = 0.05 * 0.05;
  EXPECT_NEAR(db(pec_rcs(plate(0.05, 0.05), 50.0) / (4 * pi * area * area / (lambda * lambda))), 0.0, 0.1);
}

TEST(PhysicalOptics, NearFieldPlateMatchesTheFresnelIntegral) {
  // A 10 cm plate at 1 m is one Fresnel zone wide (√(λR/2) ≈ 5 cm): PO gives ~7.5 m², between the
  // GO mirror value πR² = 3.1 m² (materials.md §6, which ignores Fresnel zones) and the far field.
  const double k = 2 * pi / lambda;
  for (double r : {0.5, 1.0}) {
    const body b = place_for_measurement(plate(0.10, 0.10), r, 0);
    const auto facets = tessellate(b, lambda / 4);
    const std::complex<double> e = scattered_field(facets, material::pec(), {0, 0, 0}, {0, 0, 0}, lambda);
    const std::complex<double> ix = fresnel_strip(0.10, r);
    const std::complex<double> j(0, 1);
    const std::complex<double> expected = -j * std::sqrt(4 * pi) / lambda * std::polar(1.0, -2 * k * r) / (r * r) * ix * ix;
    EXPECT_NEAR(db(std::norm(e) / std::norm(expected)), 0.0, 0.15) << "R = " << r;
    EXPECT_NEAR(std::arg(e / expected), 0.0, 0.05) << "R = " << r;  // the PO phase too (image source)
  }
}

TEST(PhysicalOptics, LargeNearPlateApproachesPiRSquared) {
  // 40 cm plate at 0.3 m spans ±7 Fresnel zones: residual edge ripple of a few tenths of a dB.
  EXPECT_NEAR(db(pec_rcs(plate(0.4, 0.4), 0.3) / (pi * 0.3 * 0.3)), 0.0, 1.0);
}

TEST(PhysicalOptics, LongCylinderApproachesPiAR) {
  // GO of an infinite cylinder: σ = πaR²/(R+a) → πaR (materials.md §6). A 60 cm cylinder covers
  // ±6–8 Fresnel zones along its axis: 0.5 dB allows for the edge ripple.
  const double a = 0.035;
  for (double r : {0.5, 1.0}) {
    const double go = pi * a * r * r / (r + a);
    EXPECT_NEAR(db(pec_rcs(cylinder(a, 0.6), r) / go), 0.0, 0.5) << "R = " << r;
  }
}

TEST(PhysicalOptics, DrinkCanAtOneMetre) {
  // materials.md §6: drink can (a = 33 mm, L = 115 mm) broadside at 1 m ≈ 0.10 m² (GO, far field
  // 0.55 m²). The can is only ~1.2 Fresnel zones long, so PO is within 1 dB of GO at 1 m only.
  EXPECT_NEAR(db(pec_rcs(cylinder(0.033, 0.115), 1.0) / 0.10), 0.0, 1.0);
}

TEST(PhysicalOptics, ConductorLikeHalfSpaceEqualsPec) {
  // Γ → −1 as |ε| → ∞: the reflection path must reproduce PEC (field and phase).
  const material metal_like = material::half_space(medium::constant({1.0, -1e9}));
  for (const auto& g : {sphere(0.0315), cylinder(0.035, 0.2), plate(0.1, 0.1)}) {
    const body b = place_for_measurement(g, 0.7, 10);
    const auto facets = tessellate(b, lambda / 4);
    const auto e_pec = scattered_field(facets, material::pec(), {0, 0, 0}, {0, 0, 0}, lambda);
    const auto e_ml = scattered_field(facets, metal_like, {0, 0, 0}, {0, 0, 0}, lambda);
    EXPECT_NEAR(std::abs(e_ml / e_pec - 1.0), 0.0, 1e-3) << to_string(g.shape);
  }
}

TEST(PhysicalOptics, DielectricHalfSpaceScalesByGammaSquared) {
  // materials.md §6: σ_diel ≈ ρ₀·σ_PEC for thick bodies at normal incidence.
  for (const cdouble eps : {cdouble(6.31, -0.26), cdouble(2.34, 0.0), cdouble(9.8, 0.0)}) {
    const material m = material::half_space(medium::constant(eps));
    const double rho0 = std::norm(fresnel_half_space(eps, 0.0, polarization::te));
    for (const auto& g : {sphere(0.04), cylinder(0.04, 0.15), plate(0.12, 0.12)}) {
      const body b = place_for_measurement(g, 1.0, 0);
      const double ratio = effective_rcs_m2(b, m, lambda) / effective_rcs_m2(b, material::pec(), lambda);
      EXPECT_NEAR(db(ratio / rho0), 0.0, 0.2) << to_string(g.shape) << " eps " << eps;
    }
  }
  // Water: the Debye model evaluated at the radar frequency (ρ₀ ≈ 0.48).
  const body b = place_for_measurement(sphere(0.04), 1.0, 0);
  const double ratio = effective_rcs_m2(b, material::half_space(medium::water()), lambda) /
                       effective_rcs_m2(b, material::pec(), lambda);
  EXPECT_NEAR(ratio, std::norm(fresnel_half_space(water_permittivity(c0 / lambda), 0, polarization::te)), 0.01);
}

TEST(PhysicalOptics, ThinWallFollowsSlabReflection) {
  // materials.md §4: a 2.5 mm soda-lime wall reflects ρ 0.427 at 60 GHz and 0.404 at 62 GHz,
  // twice the half-space value; a filled container sees the wall in front of water.
  const medium glass = medium::constant({6.31, -0.26});
  const body b = place_for_measurement(plate(0.12, 0.12), 1.0, 0);
  for (const auto& [f, rho] : {std::pair{60e9, 0.427}, std::pair{62e9, 0.404}}) {
    const double lam = c0 / f;
    const double ratio = effective_rcs_m2(b, material::wall(glass, 2.5e-3), lam) / effective_rcs_m2(b, material::pec(), lam);
    EXPECT_NEAR(ratio, rho, 0.01) << f;
  }
  const double lam = c0 / 62e9;
  const double filled = effective_rcs_m2(b, material::wall(glass, 2.5e-3, medium::water()), lam) /
                        effective_rcs_m2(b, material::pec(), lam);
  EXPECT_NEAR(filled, 0.196, 0.01);  // materials.md §4 table: ITU glass 2.5 mm / water at 62 GHz
}

TEST(PhysicalOptics, VerticalPolarisationSplitsIntoTeAndTm) {
  // materials.md §0 caveat: for a target offset in azimuth the vertical E is TE to the plane of
  // incidence; for a horizontal face seen from above or below (vertical plane) it is TM.
  const vec3 o{0, 0, 0};
  body turned;
  turned.shape = plate(0.1, 0.1);
  turned.centre_m = {0.0, 1.0, 0.0};
  turned.yaw_deg = 30;  // incidence ≈ 30° in the horizontal plane
  for (const auto& r : facet_returns(tessellate(turned, lambda / 4), o, o, lambda)) {
    EXPECT_NEAR(r.cos2_phi, 1.0, 0.01);
    EXPECT_NEAR(r.theta_rad * 180 / pi, 30.0, 3.5);
  }
  body below;  // a cylinder under the radar: only its top cap and the upper side are lit
  below.shape = cylinder(0.04, 0.1);
  below.centre_m = {0.0, 0.5, -0.3};
  const auto facets = tessellate(below, lambda / 4);
  int caps = 0;
  for (std::size_t i = 0; i < facets.size(); ++i) {
    if (facets[i].normal[2] < 0.99) continue;  // top-cap facets only
    const auto rets = facet_returns(std::span(&facets[i], 1), o, o, lambda);
    ASSERT_EQ(rets.size(), 1u);
    EXPECT_LT(rets[0].cos2_phi, 0.01);  // E lies in the (vertical) plane of incidence: TM
    ++caps;
  }
  EXPECT_GT(caps, 100);
}

TEST(PhysicalOptics, UnlitOrEnclosingBodiesGiveZero) {
  body around;
  around.shape = sphere(0.5);
  around.centre_m = {0, 0.1, 0};
  EXPECT_EQ(effective_rcs_m2(around, material::pec(), lambda), 0.0);
  body plate_back;  // a plate facing away (+y normal toward the radar side is its back face)
  plate_back.shape = plate(0.1, 0.1);
  plate_back.centre_m = {0, -1.0, 0};  // behind the radar, front face −y points away
  EXPECT_GT(effective_rcs_m2(plate_back, material::pec(), lambda), 0.0);  // its back face is lit
}

TEST(PhysicalOptics, EffectiveRcsIsFastEnoughForTheEstimator) {
  const geometry_hint g = cylinder(0.035, 0.20);
  const body b = place_for_measurement(g, 1.0, 5);
  effective_rcs_m2(b, material::pec(), lambda);  // warm-up
  const auto t0 = std::chrono::steady_clock::now();
  const double sigma = effective_rcs_m2(b, material::pec(), lambda);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GT(sigma, 0.05);
  EXPECT_LT(ms, 50.0);
  RecordProperty("cylinder_20cm_1m_ms", std::to_string(ms));
}
