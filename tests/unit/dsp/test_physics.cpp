// llmaterial/physics/reflection.hpp: the helpers llmaterial_rag reads (the shared formulas
// themselves are tested through dsp's names in test_fresnel.cpp).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "llmaterial/physics/reflection.hpp"

using namespace llmaterial::physics;

namespace {
constexpr double deg = pi / 180.0;
}

TEST(Physics, SlabReflectionIsTheAiryFormula) {
  // A single slab between air half-spaces: Γ = Γ1 (1 − e^{−2jδ}) / (1 − Γ1² e^{−2jδ}),
  // Γ1 = (1 − n)/(1 + n), δ = k0 d n (ITU-R P.2040 §2.2.2), written out independently here.
  for (const cdouble eps : {cdouble(6.31, -0.26), cdouble(2.6, -0.02), cdouble(30.0, -20.0), cdouble(1.0, 0.0)}) {
    for (const double d : {0.5e-3, 2.0e-3, 2.5e-3, 6e-3}) {
      for (const double f : {58e9, 60e9, 62e9}) {
        const cdouble n = std::sqrt(eps);
        const cdouble g1 = (1.0 - n) / (1.0 + n);
        const cdouble e = std::exp(cdouble(0, -2) * (2 * pi * f / speed_of_light_mps) * d * n);
        const double airy = std::norm(g1 * (1.0 - e) / (1.0 - g1 * g1 * e));
        EXPECT_NEAR(slab_power_reflection(eps, d, f), airy, 1e-12) << eps << " " << d << " " << f;
      }
    }
  }
}

TEST(Physics, ReflectionMagnitudeIsEq8Clamped) {
  for (double eps = 1.0; eps < 90; eps *= 1.5)
    for (double psi = 0; psi <= 60; psi += 15)
      EXPECT_NEAR(reflection_magnitude({eps, -0.1 * eps}, psi * deg),
                  std::abs(fresnel_half_space({eps, -0.1 * eps}, psi * deg, polarization::tm)), 1e-14);
  EXPECT_DOUBLE_EQ(reflection_magnitude({1.0, 0.0}), 0.0);  // air on air reflects nothing
  EXPECT_LE(reflection_magnitude({1e12, -1e12}), 1.0);
}

TEST(Physics, LosslessPermittivityInvertsEq8AndSaysWhatConductorsGive) {
  for (double eps = 1.2; eps < 80; eps *= 1.3) {
    for (double psi = 0; psi <= 45; psi += 9) {
      const double g = reflection_magnitude({eps, 0}, psi * deg);
      const double back = lossless_permittivity(g, psi * deg);
      EXPECT_NEAR(back, eps, 1e-7 * eps) << eps << " at " << psi << "°";
      // Every root reproduces Γ: substitute back.
      EXPECT_NEAR(reflection_magnitude({back, 0}, psi * deg), g, 1e-10);
    }
  }
  EXPECT_EQ(lossless_permittivity(1.0), std::numeric_limits<double>::infinity());
  EXPECT_EQ(lossless_permittivity(std::nan("")), std::numeric_limits<double>::infinity());
  EXPECT_EQ(lossless_permittivity(0.0), 1.0);
  EXPECT_EQ(lossless_permittivity(-0.2), 1.0);
  // The discriminant of eq. 15 is a²(a² − sin²2ψ) ≥ 0: a real root at any Γ < 1 and ψ < 90°.
  for (double g = 0.01; g < 1; g += 0.07)
    for (double psi = 0; psi < 89; psi += 11) {
      const auto r = lossless_permittivity_roots(g, psi * deg);
      EXPECT_TRUE(std::isfinite(r.high) && r.high >= 1.0) << g << " " << psi;
    }
}
