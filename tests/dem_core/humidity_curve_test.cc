// The tabulated Delta phi(RH): piecewise-linear values, exact at the points,
// no extrapolation, and one message per invalid table.
#include "tribo/dem/humidity_curve.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {
namespace {

// Delta phi falling with RH, steeper above 50 % (a made-up but typical shape).
HumidityCurve Curve() { return HumidityCurve({10.0, 30.0, 50.0, 90.0}, {0.8, 0.6, 0.5, 0.1}); }

TEST(HumidityCurve, ExactAtTheTabulatedPoints) {
  const HumidityCurve c = Curve();
  EXPECT_EQ(c.Evaluate(10.0), 0.8);
  EXPECT_EQ(c.Evaluate(30.0), 0.6);
  EXPECT_EQ(c.Evaluate(50.0), 0.5);
  EXPECT_EQ(c.Evaluate(90.0), 0.1);
  EXPECT_EQ(c.min_rh_percent(), 10.0);
  EXPECT_EQ(c.max_rh_percent(), 90.0);
}

TEST(HumidityCurve, LinearBetweenThePoints) {
  // Tolerance 1e-12 eV: one linear interpolation in doubles is good to ~1e-16.
  constexpr double kTol_eV = 1e-12;
  const HumidityCurve c = Curve();
  EXPECT_NEAR(c.Evaluate(20.0), 0.7, kTol_eV);
  EXPECT_NEAR(c.Evaluate(15.0), 0.75, kTol_eV);
  EXPECT_NEAR(c.Evaluate(40.0), 0.55, kTol_eV);
  EXPECT_NEAR(c.Evaluate(60.0), 0.5 + (60.0 - 50.0) / 40.0 * (0.1 - 0.5), kTol_eV);  // 0.4
  EXPECT_NEAR(c.Evaluate(87.5), 0.125, kTol_eV);
  // Continuous at a point from both sides.
  EXPECT_NEAR(c.Evaluate(std::nextafter(50.0, 0.0)), 0.5, kTol_eV);
  EXPECT_NEAR(c.Evaluate(std::nextafter(50.0, 100.0)), 0.5, kTol_eV);
  // Two points: one straight line, also increasing Delta phi and negative values.
  const HumidityCurve line({0.0, 100.0}, {-0.2, 0.3});
  EXPECT_NEAR(line.Evaluate(42.0), -0.2 + 0.42 * 0.5, kTol_eV);
}

TEST(HumidityCurve, OutsideTheTabulatedRangeIsAnErrorNamingTheRange) {
  const HumidityCurve c = Curve();
  for (const double rh : {9.999, 90.5, 0.0, 100.0, std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_FALSE(c.Covers(rh)) << rh;
    try {
      c.Evaluate(rh);
      ADD_FAILURE() << "evaluated at RH = " << rh;
    } catch (const ConfigError& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("charging.relative_humidity_percent must be within the range of "
                        "charging.humidity_curve.rh_percent, [10, 90]; got ",
                        0),
                0u)
          << m;
    }
  }
}

struct BadTable {
  std::vector<double> rh, dphi;
  std::string message;
};

TEST(HumidityCurve, InvalidTablesAreRefusedWithOneMessage) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<BadTable> cases = {
      {{50.0}, {0.5}, "charging.humidity_curve.rh_percent must hold at least 2 points; got 1"},
      {{}, {}, "charging.humidity_curve.rh_percent must hold at least 2 points; got 0"},
      {{10.0, 50.0, 90.0},
       {0.8, 0.5},
       "charging.humidity_curve.work_function_difference_eV must hold as many points as "
       "charging.humidity_curve.rh_percent (3); got 2"},
      {{10.0, 50.0, 50.0},
       {0.8, 0.5, 0.4},
       "charging.humidity_curve.rh_percent must be strictly increasing; got 50 after 50 (entries 2 and 3)"},
      {{10.0, 60.0, 50.0},
       {0.8, 0.5, 0.4},
       "charging.humidity_curve.rh_percent must be strictly increasing; got 50 after 60 (entries 2 and 3)"},
      {{-5.0, 50.0}, {0.8, 0.5}, "charging.humidity_curve.rh_percent must be in [0, 100]; got -5 (entry 1)"},
      {{10.0, 120.0}, {0.8, 0.5}, "charging.humidity_curve.rh_percent must be in [0, 100]; got 120 (entry 2)"},
      {{10.0, nan}, {0.8, 0.5}, "charging.humidity_curve.rh_percent must be in [0, 100]; got nan (entry 2)"},
      {{10.0, 50.0},
       {0.8, std::numeric_limits<double>::infinity()},
       "charging.humidity_curve.work_function_difference_eV must be finite; got inf (entry 2)"},
  };
  for (const BadTable& c : cases) {
    EXPECT_EQ(HumidityCurve::Validate(c.rh, c.dphi), c.message);
    try {
      HumidityCurve curve(c.rh, c.dphi);
      ADD_FAILURE() << "accepted: " << c.message;
    } catch (const ConfigError& e) {
      EXPECT_EQ(std::string(e.what()), c.message);
    }
  }
  EXPECT_EQ(HumidityCurve::Validate(std::vector<double>{0.0, 100.0}, std::vector<double>{0.5, 0.5}), "");
}

}  // namespace
}  // namespace tribo::dem
