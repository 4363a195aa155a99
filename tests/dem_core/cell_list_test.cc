// The uniform-grid binning of the broad phase: grid size, every point in the
// cell that contains it (or the nearest border cell), and the CSR layout.
#include "tribo/dem/cell_list.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace tribo::dem {
namespace {

std::vector<Vec3> RandomPoints(std::size_t n, const Vec3& lo, const Vec3& hi, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Vec3> x(n);
  for (auto& p : x) p = lo + (hi - lo).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
  return x;
}

// The cell a point belongs to, computed independently: floor of the scaled
// offset, clamped into the grid.
std::array<int, 3> ExpectedCell(const Vec3& x, const Vec3& lower, double size, const std::array<int, 3>& dims) {
  std::array<int, 3> c;
  for (int d = 0; d < 3; ++d) {
    const double u = std::floor((x[d] - lower[d]) / size);
    c[d] = static_cast<int>(std::clamp(u, 0.0, static_cast<double>(dims[d] - 1)));
  }
  return c;
}

TEST(CellList, GridHasCubicCellsOfAtLeastTheRequestedSize) {
  CellList cells;
  const Vec3 lower(-0.015, -0.015, -0.0005), upper(0.015, 0.015, 0.0405);
  const double size = 1.1e-3;
  cells.Bin(RandomPoints(10, lower, upper, 1), lower, upper, size);
  for (int d = 0; d < 3; ++d)
    EXPECT_EQ(cells.dims()[d], static_cast<int>(std::ceil((upper[d] - lower[d]) / size))) << "axis " << d;
  // A flat box still gets one layer of cells.
  cells.Bin(RandomPoints(10, lower, upper, 2), lower, Vec3(upper.x(), upper.y(), lower.z()), size);
  EXPECT_EQ(cells.dims()[2], 1);
}

TEST(CellList, EveryPointIsInExactlyOneCellThatContainsIt) {
  const Vec3 lower(0.0, -1e-3, 2e-3), upper(8e-3, 5e-3, 9e-3);
  const double size = 0.9e-3;
  // Points inside and up to 3 mm outside the box on every side.
  std::vector<Vec3> x = RandomPoints(3000, lower - Vec3::Constant(3e-3), upper + Vec3::Constant(3e-3), 7);
  x.push_back(lower);
  x.push_back(upper);                         // on the far faces
  x.push_back(Vec3(1e3, -1e3, 0.5 * (lower.z() + upper.z())));  // very far
  CellList cells;
  cells.Bin(x, lower, upper, size);
  const auto& dims = cells.dims();
  const auto start = cells.cell_start();
  const auto members = cells.cell_particle();
  const std::size_t num_cells = static_cast<std::size_t>(dims[0]) * dims[1] * dims[2];
  ASSERT_EQ(start.size(), num_cells + 1);
  EXPECT_EQ(start.front(), 0u);
  EXPECT_EQ(start.back(), x.size());
  ASSERT_EQ(members.size(), x.size());
  std::vector<int> seen(x.size(), 0);
  for (std::size_t c = 0; c < num_cells; ++c) {
    ASSERT_LE(start[c], start[c + 1]);
    for (std::uint32_t m = start[c]; m < start[c + 1]; ++m) {
      const std::uint32_t i = members[m];
      ASSERT_LT(i, x.size());
      ++seen[i];
      const auto cell = cells.CellOf(x[i]);
      EXPECT_EQ(cells.Index(cell[0], cell[1], cell[2]), static_cast<std::int64_t>(c));
      EXPECT_EQ(cell, ExpectedCell(x[i], lower, size, dims)) << "point " << i;
      // Counting sort: the points of a cell stay in index order.
      if (m > start[c]) {
        EXPECT_LT(members[m - 1], i);
      }
    }
  }
  for (std::size_t i = 0; i < x.size(); ++i) EXPECT_EQ(seen[i], 1) << "point " << i;
}

TEST(CellList, CellsOfARowAreContiguous) {
  // The neighbour search reads cells cx-1..cx+1 of one row as one CSR range.
  CellList cells;
  cells.Bin(RandomPoints(50, Vec3::Zero(), Vec3::Constant(5e-3), 3), Vec3::Zero(), Vec3::Constant(5e-3), 1e-3);
  const auto& d = cells.dims();
  for (int cz = 0; cz < d[2]; ++cz)
    for (int cy = 0; cy < d[1]; ++cy)
      for (int cx = 0; cx + 1 < d[0]; ++cx)
        EXPECT_EQ(cells.Index(cx + 1, cy, cz), cells.Index(cx, cy, cz) + 1);
  EXPECT_EQ(cells.Index(d[0] - 1, d[1] - 1, d[2] - 1), static_cast<std::int64_t>(d[0]) * d[1] * d[2] - 1);
}

TEST(CellList, NonFinitePointsAreBinnedIntoABorderCell) {
  std::vector<Vec3> x = {Vec3(1e-3, 1e-3, 1e-3),
                         Vec3(std::numeric_limits<double>::quiet_NaN(), 1e-3, 1e-3),
                         Vec3(std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(), 0.0)};
  CellList cells;
  cells.Bin(x, Vec3::Zero(), Vec3::Constant(4e-3), 1e-3);
  EXPECT_EQ(cells.cell_start().back(), 3u);
  for (const Vec3& p : x) {
    const auto c = cells.CellOf(p);
    for (int d = 0; d < 3; ++d) {
      EXPECT_GE(c[d], 0);
      EXPECT_LT(c[d], cells.dims()[d]);
    }
  }
  EXPECT_EQ(cells.CellOf(x[2])[0], cells.dims()[0] - 1);
  EXPECT_EQ(cells.CellOf(x[2])[1], 0);
}

TEST(CellList, RebinningReplacesThePreviousGrid) {
  CellList cells;
  cells.Bin(RandomPoints(500, Vec3::Zero(), Vec3::Constant(1e-2), 4), Vec3::Zero(), Vec3::Constant(1e-2), 1e-3);
  const std::vector<Vec3> few = RandomPoints(5, Vec3::Zero(), Vec3::Constant(2e-3), 5);
  cells.Bin(few, Vec3::Zero(), Vec3::Constant(2e-3), 1e-3);
  EXPECT_EQ(cells.dims(), (std::array<int, 3>{2, 2, 2}));
  EXPECT_EQ(cells.cell_start().size(), 9u);
  EXPECT_EQ(cells.cell_start().back(), 5u);
  EXPECT_EQ(cells.cell_particle().size(), 5u);
}

}  // namespace
}  // namespace tribo::dem
