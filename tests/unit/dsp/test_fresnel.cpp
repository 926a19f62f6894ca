#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "llmaterial/dsp/fresnel.hpp"

using namespace llmaterial::dsp;

namespace {
constexpr double deg = 3.14159265358979323846 / 180.0;
}

TEST(Fresnel, NormalIncidenceMatchesClosedForm) {
  for (double eps : {2.05, 3.0, 6.31, 9.8, 30.0}) {
    const double g0 = (std::sqrt(eps) - 1.0) / (std::sqrt(eps) + 1.0);
    EXPECT_NEAR(std::abs(fresnel_half_space({eps, 0}, 0.0, polarization::tm)), g0, 1e-12);
    EXPECT_NEAR(std::abs(fresnel_half_space({eps, 0}, 0.0, polarization::te)), g0, 1e-12);
  }
}

TEST(Fresnel, ReflectanceTableOfMaterialsNote) {
  // materials.md §3 (DERIVED): soda-lime 6.31 − j0.26: ρ(0) 0.1856, TM 20° 0.1673, TE 40° 0.2711.
  const cdouble glass(6.31, -0.26);
  EXPECT_NEAR(std::norm(fresnel_half_space(glass, 0.0, polarization::tm)), 0.1856, 5e-4);
  EXPECT_NEAR(std::norm(fresnel_half_space(glass, 20 * deg, polarization::tm)), 0.1673, 5e-4);
  EXPECT_NEAR(std::norm(fresnel_half_space(glass, 40 * deg, polarization::te)), 0.2711, 5e-4);
  // Water 20 °C at 60 GHz: 10.88 − j19.72, ρ(0) 0.4843.
  const cdouble water = water_permittivity(60e9, 20.0);
  EXPECT_NEAR(water.real(), 10.88, 0.02);
  EXPECT_NEAR(water.imag(), -19.72, 0.02);
  EXPECT_NEAR(std::norm(fresnel_half_space(water, 0.0, polarization::tm)), 0.4843, 1e-3);
  const cdouble water25 = water_permittivity(60e9, 25.0);
  EXPECT_NEAR(water25.real(), 12.10, 0.02);
  EXPECT_NEAR(water25.imag(), -21.44, 0.02);
}

TEST(Fresnel, MultilayerWithoutLayersIsHalfSpace) {
  for (auto pol : {polarization::te, polarization::tm}) {
    for (double th : {0.0, 15 * deg, 35 * deg}) {
      const cdouble a = multilayer_reflection({}, {4.6, -0.046}, th, 61e9, pol);
      const cdouble b = fresnel_half_space({4.6, -0.046}, th, pol);
      EXPECT_NEAR(std::abs(a - b), 0.0, 1e-12);
    }
  }
}

TEST(Fresnel, ThinGlassWallMatchesSlabTable) {
  // materials.md §4: soda-lime wall 2.5 mm: ρ 0.427 at 60 GHz, 0.404 at 62 GHz; 2.0 mm: 0.015 / 0.057.
  const std::vector<layer> wall25{{cdouble(6.31, -0.26), 2.5e-3}};
  const std::vector<layer> wall20{{cdouble(6.31, -0.26), 2.0e-3}};
  EXPECT_NEAR(std::norm(multilayer_reflection(wall25, 1.0, 0.0, 60e9, polarization::te)), 0.427, 0.01);
  EXPECT_NEAR(std::norm(multilayer_reflection(wall25, 1.0, 0.0, 62e9, polarization::te)), 0.404, 0.01);
  EXPECT_NEAR(std::norm(multilayer_reflection(wall20, 1.0, 0.0, 60e9, polarization::te)), 0.015, 0.005);
  EXPECT_NEAR(std::norm(multilayer_reflection(wall20, 1.0, 0.0, 62e9, polarization::te)), 0.057, 0.01);
  // A half-wave lossless wall is almost invisible; a quarter-wave wall reflects ((ε−1)/(ε+1))².
  const double eps = 6.0, f = 62e9, lambda = 299792458.0 / f;
  const std::vector<layer> half{{cdouble(eps, 0), lambda / (2 * std::sqrt(eps))}};
  const std::vector<layer> quarter{{cdouble(eps, 0), lambda / (4 * std::sqrt(eps))}};
  EXPECT_LT(std::norm(multilayer_reflection(half, 1.0, 0.0, f, polarization::tm)), 1e-12);
  EXPECT_NEAR(std::norm(multilayer_reflection(quarter, 1.0, 0.0, f, polarization::tm)),
              std::pow((eps - 1) / (eps + 1), 2), 1e-9);
}

TEST(Fresnel, InversionRoundTripsOverEpsAndAngle) {
  // Issue: eq. 15 round trips over ε 1.5–80 and 0–40°.
  for (auto pol : {polarization::tm, polarization::te}) {
    for (double eps = 1.5; eps <= 80.0; eps *= 1.37) {
      for (double psi_deg = 0.0; psi_deg <= 40.0; psi_deg += 5.0) {
        const double g = std::abs(fresnel_half_space({eps, 0}, psi_deg * deg, pol));
        auto inv = invert_fresnel(g, psi_deg * deg, pol);
        ASSERT_TRUE(inv) << inv.error().message;
        EXPECT_NEAR(inv->eps_r, eps, 1e-6 * eps) << "eps " << eps << " psi " << psi_deg << " " << to_string(pol);
        EXPECT_LT(inv->residual, 1e-9);
      }
    }
  }
}

TEST(Fresnel, Eq16AtNormalIncidence) {
  for (double g : {0.05, 0.2, 0.43, 0.7}) {
    auto inv = invert_fresnel(g, 0.0);
    ASSERT_TRUE(inv);
    EXPECT_NEAR(inv->eps_r, std::pow((1 + g) / (1 - g), 2), 1e-9);
    EXPECT_NEAR(inv->other_root, 0.0, 1e-9);
  }
}

TEST(Fresnel, InversionRejectsOutOfDomain) {
  auto conductor = invert_fresnel(1.0, 0.0);
  ASSERT_FALSE(conductor);
  EXPECT_NE(conductor.error().message.find("conductor-like"), std::string::npos);
  EXPECT_FALSE(invert_fresnel(-0.1, 0.0));
  EXPECT_FALSE(invert_fresnel(std::nan(""), 0.0));
  auto steep = invert_fresnel(0.3, 95 * deg);
  ASSERT_FALSE(steep);
  EXPECT_NE(steep.error().message.find("incidence angle"), std::string::npos);
}
