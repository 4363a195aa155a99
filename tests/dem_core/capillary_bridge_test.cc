// The liquid bridge kernel (tribo/dem/capillary_bridge.hpp) against the
// Kelvin equation, the Derjaguin integral it is the closed form of, its
// limits, and the orders of magnitude of DESIGN.md sec. 2.6.
#include "tribo/dem/capillary_bridge.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tribo::dem {
namespace {

constexpr double kDeg = kPi / 180.0;

CapillaryOptions On() {
  CapillaryOptions o;
  o.enabled = true;
  return o;
}

TEST(CapillaryBridge, TheKelvinRadiusOfWater) {
  const CapillaryOptions o = On();
  // gamma V_m / (R T) = 0.072 * 1.805e-5 / (8.314 * 298.15) = 5.242e-10 m.
  EXPECT_NEAR(KelvinLength_m(o), 5.2425e-10, 1e-13);
  EXPECT_NEAR(KelvinRadius_m(50.0, o), 5.2425e-10 / std::log(2.0), 1e-13);
  EXPECT_TRUE(std::isinf(KelvinRadius_m(100.0, o)));
  EXPECT_EQ(KelvinRadius_m(0.0, o), 0.0);
}

TEST(CapillaryBridge, TheOnsetIsWhereTheKelvinGapSpansTheAsperities) {
  const CapillaryOptions o = On();
  const double pe = 95.0 * kDeg, glass = 20.0 * kDeg;
  const double onset = CapillaryOnsetHumidity_percent(pe, glass, o);
  EXPECT_GT(onset, 55.0);  // about 60 % for 1 nm
  EXPECT_LT(onset, 65.0);
  EXPECT_NEAR(KelvinRadius_m(onset, o) * (std::cos(pe) + std::cos(glass)), o.asperity_height_m, 1e-15);
  EXPECT_FALSE(FormCapillaryBridge(0.5e-3, onset - 1.0, pe, glass, o).exists());
  EXPECT_TRUE(FormCapillaryBridge(0.5e-3, onset + 1.0, pe, glass, o).exists());
  // Two polyethylene surfaces never hold a meniscus: cos 95 + cos 95 < 0.
  EXPECT_EQ(CapillaryOnsetHumidity_percent(pe, pe, o), 100.0);
  EXPECT_FALSE(FormCapillaryBridge(0.25e-3, 99.0, pe, pe, o).exists());
  // Off means off.
  CapillaryOptions off = o;
  off.enabled = false;
  EXPECT_FALSE(FormCapillaryBridge(0.5e-3, 90.0, pe, glass, off).exists());
}

TEST(CapillaryBridge, TheContactForceHoldsAMillimetreSphereAgainstManyTimesItsWeight) {
  const CapillaryOptions o = On();
  const double r = 0.5e-3, pe = 95.0 * kDeg, glass = 20.0 * kDeg;
  const CapillaryBridge b = FormCapillaryBridge(r, 80.0, pe, glass, o);
  ASSERT_TRUE(b.exists());
  // 2 pi R gamma (cos theta_1 + cos theta_2) = 1.93e-4 N against m g = 4.9e-6 N.
  const double f0 = 2.0 * kPi * r * 0.072 * (std::cos(pe) + std::cos(glass));
  EXPECT_DOUBLE_EQ(b.force_at_contact_N, f0);
  EXPECT_NEAR(f0, 1.93e-4, 0.01e-4);
  const double weight = 950.0 * 4.0 / 3.0 * kPi * r * r * r * kStandardGravity_m_per_s2;
  EXPECT_GT(b.Force_N(0.0) / weight, 30.0);
  EXPECT_DOUBLE_EQ(b.Force_N(-1e-6), f0);  // overlapping: the contact value
}

// The Derjaguin integral the closed form comes from: at gap D the meniscus
// edge x_m holds V = pi x_m^2 D + pi x_m^4 / (4 R*), and the Laplace
// pressure gamma (cos theta_1 + cos theta_2) / h(x_m) acts on pi x_m^2, with
// h(x) = D + x^2 / (2 R*). Solved for x_m^2 by bisection.
double DerjaguinForce(double gap, double volume, double reduced_radius, double gamma, double wetting) {
  double lo = 0.0, hi = 1.0;
  auto v = [&](double y) { return kPi * y * gap + kPi * y * y / (4.0 * reduced_radius); };
  while (v(hi) < volume) hi *= 2.0;
  for (int i = 0; i < 200; ++i) ((v(0.5 * (lo + hi)) < volume) ? lo : hi) = 0.5 * (lo + hi);
  const double y = 0.5 * (lo + hi);
  return kPi * y * gamma * wetting / (gap + y / (2.0 * reduced_radius));
}

TEST(CapillaryBridge, TheForceAgainstSeparationIsTheDerjaguinIntegral) {
  const CapillaryOptions o = On();
  const double pe = 95.0 * kDeg, glass = 20.0 * kDeg, wetting = std::cos(pe) + std::cos(glass);
  for (const double r_star : {0.5e-3, 0.25e-3, 2e-5}) {
    for (const double rh : {70.0, 90.0, 98.0}) {
      const CapillaryBridge b = FormCapillaryBridge(r_star, rh, pe, glass, o);
      ASSERT_TRUE(b.exists());
      double previous = b.force_at_contact_N;
      for (double frac = 1e-4; frac <= 1.0; frac *= 1.7) {
        const double gap = frac * b.rupture_distance_m;
        const double f = b.Force_N(gap);
        EXPECT_NEAR(f, DerjaguinForce(gap, b.volume_m3, r_star, 0.072, wetting), 1e-9 * b.force_at_contact_N)
            << r_star << " " << rh << " " << gap;
        EXPECT_LT(f, previous);  // falls as the bridge stretches
        previous = f;
      }
      // Far out, F -> F_0 V / (2 pi R* D^2).
      const double far = 30.0 * std::sqrt(b.volume_m3 / (kPi * r_star));
      const CapillaryBridge stretched{b.volume_m3, r_star, b.force_at_contact_N, 10.0 * far};
      EXPECT_NEAR(stretched.Force_N(far) / (b.force_at_contact_N * b.volume_m3 / (2.0 * kPi * r_star * far * far)),
                  1.0, 2e-3);
    }
  }
}

TEST(CapillaryBridge, ItBreaksAtTheRuptureDistance) {
  const CapillaryOptions o = On();
  const double pe = 95.0 * kDeg, glass = 20.0 * kDeg;
  const CapillaryBridge b = FormCapillaryBridge(0.5e-3, 85.0, pe, glass, o);
  // Lian et al. 1993: (1 + theta / 2) V^(1/3) with the mean angle, 57.5 degrees.
  EXPECT_NEAR(b.rupture_distance_m, (1.0 + 0.5 * 57.5 * kDeg) * std::cbrt(b.volume_m3), 1e-18);
  // V = pi R* (h_K^2 - h_a^2).
  const double h_k = KelvinRadius_m(85.0, o) * (std::cos(pe) + std::cos(glass));
  EXPECT_NEAR(b.volume_m3, kPi * 0.5e-3 * (h_k * h_k - 1e-18), 1e-30);
  EXPECT_GT(b.Force_N(b.rupture_distance_m), 0.0);
  EXPECT_EQ(b.Force_N(1.0001 * b.rupture_distance_m), 0.0);
  // More humidity, more liquid, a longer bridge.
  EXPECT_GT(FormCapillaryBridge(0.5e-3, 95.0, pe, glass, o).rupture_distance_m, b.rupture_distance_m);
}

TEST(CapillaryBridge, BadOptionsAreNamed) {
  CapillaryOptions o = On();
  EXPECT_EQ(o.Validate(), "");
  o.contact_angle_wall_deg = 200.0;
  EXPECT_EQ(o.Validate(), "contact.capillary.contact_angle_wall_deg must be in [0, 180]; got 200");
  o = On();
  o.asperity_height_m = -1.0;
  EXPECT_EQ(o.Validate(), "contact.capillary.asperity_height_m must be in [0, 1e-6]; got -1");
}

}  // namespace
}  // namespace tribo::dem
