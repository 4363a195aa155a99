// The half Verlet list against the all-pairs reference, its rebuild trigger,
// and the contact history it carries over rebuilds and renumberings.
#include "tribo/dem/neighbor_list.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include "dem_test_support.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

using Pairs = std::vector<std::pair<std::uint32_t, std::uint32_t>>;

constexpr double kSkin_m = 1.0e-4;

Pairs ListedPairs(const NeighborList& list) {
  Pairs pairs;
  const auto row = list.row_begin();
  const auto nbr = list.neighbor();
  for (std::uint32_t i = 0; i + 1 < row.size(); ++i)
    for (std::uint32_t k = row[i]; k < row[i + 1]; ++k) pairs.emplace_back(i, nbr[k]);
  return pairs;
}

struct Packing {
  std::vector<Vec3> x;
  std::vector<double> r;
};

// n spheres at uniform random centres in [0, box]^3 (overlaps allowed), radii
// uniform in [r_min, r_max]; `far` of them thrown 5 cm outside the box.
Packing RandomPacking(std::size_t n, double box_m, double r_min_m, double r_max_m, std::uint64_t seed,
                      std::size_t far = 0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Packing p;
  for (std::size_t i = 0; i < n; ++i) {
    p.x.emplace_back(box_m * u(rng), box_m * u(rng), box_m * u(rng));
    p.r.push_back(r_min_m + (r_max_m - r_min_m) * u(rng));
  }
  for (std::size_t i = 0; i < far && i < n; ++i) {
    // Far away, in pairs close to each other, so that clamped cells must still find them.
    p.x[i] = Vec3(0.05 + 1e-4 * (i / 2), -0.05, 0.02 * (i % 3));
  }
  return p;
}

struct BuildCase {
  bool polydisperse;
  std::uint64_t seed;
  int threads;
  double grid_fraction;  // the grid box covers this central fraction of the packing's box
  std::size_t far;       // particles far outside the grid box
};

void PrintTo(const BuildCase& c, std::ostream* out) {
  *out << (c.polydisperse ? "polydisperse" : "monodisperse") << ", seed " << c.seed << ", " << c.threads
       << " thread(s), grid " << c.grid_fraction << " of the box, " << c.far << " far outside";
}

std::string CaseName(const ::testing::TestParamInfo<BuildCase>& info) {
  const BuildCase& c = info.param;
  return std::string(c.polydisperse ? "poly" : "mono") + "_seed" + std::to_string(c.seed) + "_threads" +
         std::to_string(c.threads) + "_grid" + std::to_string(static_cast<int>(c.grid_fraction * 100)) +
         "_far" + std::to_string(c.far);
}

class NeighborListBuild : public ::testing::TestWithParam<BuildCase> {};

TEST_P(NeighborListBuild, GivesTheBruteForcePairSet) {
  const BuildCase c = GetParam();
  const double box = 8e-3;
  const Packing p = c.polydisperse ? RandomPacking(600, box, 0.2e-3, 0.8e-3, c.seed, c.far)
                                   : RandomPacking(600, box, 0.5e-3, 0.5e-3, c.seed, c.far);
  const double lo = 0.5 * (1 - c.grid_fraction) * box, hi = box - lo;
  NeighborList list;
  list.Build(p.x, p.r, Vec3::Constant(lo), Vec3::Constant(hi), kSkin_m, c.threads);
  const Pairs expected = BruteForcePairs(p.x, p.r, kSkin_m);
  const Pairs listed = ListedPairs(list);
  ASSERT_GT(expected.size(), 500u) << "the packing should have many pairs";
  EXPECT_EQ(list.num_particles(), p.x.size());
  EXPECT_EQ(list.num_pairs(), expected.size());
  // Rows are in ascending partner order, partners above i, so the listed
  // sequence must equal the (lexicographically ordered) reference exactly.
  EXPECT_TRUE(listed == expected) << listed.size() << " listed vs " << expected.size() << " expected";
  for (const auto& [i, j] : expected) {
    const std::int64_t k = list.Find(i, j);
    ASSERT_GE(k, 0) << "Find misses pair " << i << "," << j;
    EXPECT_EQ(list.neighbor()[static_cast<std::size_t>(k)], j);
    EXPECT_EQ(list.in_contact()[static_cast<std::size_t>(k)], 0);
    EXPECT_EQ(list.tangential_displacement_m()[static_cast<std::size_t>(k)], Vec3::Zero());
  }
  EXPECT_EQ(list.Find(0, 0), -1);
  EXPECT_EQ(list.Find(static_cast<std::uint32_t>(p.x.size()), 0), -1);
}

INSTANTIATE_TEST_SUITE_P(
    RandomPackings, NeighborListBuild,
    ::testing::Values(BuildCase{false, 1, 1, 1.0, 0}, BuildCase{false, 2, 2, 1.0, 0},
                      BuildCase{true, 3, 1, 1.0, 0}, BuildCase{true, 4, 2, 1.0, 0},
                      BuildCase{false, 5, 1, 0.5, 0}, BuildCase{true, 6, 2, 0.5, 0},
                      BuildCase{true, 7, 1, 0.3, 12}, BuildCase{false, 8, 2, 0.3, 12}),
    CaseName);

TEST(NeighborList, OneAndTwoThreadsGiveTheSameArrays) {
  const Packing p = RandomPacking(800, 9e-3, 0.3e-3, 0.6e-3, 42, 4);
  NeighborList one, two;
  one.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(9e-3), kSkin_m, 1);
  two.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(9e-3), kSkin_m, 2);
  EXPECT_TRUE(std::ranges::equal(one.row_begin(), two.row_begin()));
  EXPECT_TRUE(std::ranges::equal(one.neighbor(), two.neighbor()));
}

TEST(NeighborList, FewerParticlesThanThreads) {
  for (std::size_t n : {1u, 2u, 3u}) {
    const Packing p = RandomPacking(n, 1.2e-3, 0.5e-3, 0.5e-3, 9);
    NeighborList list;
    list.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(1.2e-3), kSkin_m, 4);
    EXPECT_EQ(list.num_particles(), n);
    EXPECT_TRUE(ListedPairs(list) == BruteForcePairs(p.x, p.r, kSkin_m)) << n << " particles";
  }
}

TEST(NeighborList, RebuildIsNeededOnceAParticleMovesHalfTheSkin) {
  const Packing p = RandomPacking(200, 6e-3, 0.5e-3, 0.5e-3, 3);
  NeighborList list;
  EXPECT_FALSE(list.built());
  EXPECT_TRUE(list.NeedsRebuild(p.x)) << "never built";
  list.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(6e-3), kSkin_m, 1);
  EXPECT_TRUE(list.built());
  EXPECT_EQ(list.builds(), 1);
  EXPECT_FALSE(list.NeedsRebuild(p.x));
  EXPECT_DOUBLE_EQ(list.RebuildThreshold_m2(), 0.25 * kSkin_m * kSkin_m);
  const Vec3 direction = Vec3(1.0, -2.0, 0.5).normalized();
  for (std::size_t i : {std::size_t{0}, std::size_t{117}, std::size_t{199}}) {
    std::vector<Vec3> moved = p.x;
    moved[i] += 0.49 * kSkin_m * direction;
    EXPECT_FALSE(list.NeedsRebuild(moved)) << "0.49 skin, particle " << i;
    EXPECT_NEAR(list.DisplacementSinceBuild_m2(i, moved[i]), std::pow(0.49 * kSkin_m, 2), 1e-20);
    moved[i] = p.x[i] + 0.51 * kSkin_m * direction;
    EXPECT_TRUE(list.NeedsRebuild(moved)) << "0.51 skin, particle " << i;
  }
  // Every particle moving 0.49 skin is still fine: the pair cut-off keeps a skin.
  std::vector<Vec3> all = p.x;
  for (auto& x : all) x += 0.49 * kSkin_m * direction;
  EXPECT_FALSE(list.NeedsRebuild(all));
  std::vector<Vec3> fewer(p.x.begin(), p.x.end() - 1);
  EXPECT_TRUE(list.NeedsRebuild(fewer)) << "a different particle count needs a build";
}

TEST(NeighborList, ListValidUntilRebuildCoversEveryContact) {
  // The point of the skin: after moves of up to skin/2 each, every pair that
  // touches is still in the list built before the moves.
  Packing p = RandomPacking(500, 7e-3, 0.3e-3, 0.6e-3, 77);
  NeighborList list;
  list.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(7e-3), kSkin_m, 1);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01;
  for (auto& x : p.x) x += 0.4999 * kSkin_m * Vec3(n01(rng), n01(rng), n01(rng)).normalized();
  ASSERT_FALSE(list.NeedsRebuild(p.x));
  for (const auto& [i, j] : BruteForcePairs(p.x, p.r, 0.0))
    EXPECT_GE(list.Find(i, j), 0) << "touching pair " << i << "," << j << " missing";
}

TEST(NeighborList, ContactHistoryIsCarriedOverARebuild) {
  Packing p = RandomPacking(300, 6e-3, 0.5e-3, 0.5e-3, 21);
  NeighborList list;
  list.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(6e-3), kSkin_m, 2);
  // Mark every third listed pair as touching with a distinct history.
  std::vector<std::tuple<std::uint32_t, std::uint32_t, Vec3>> marked;
  const Pairs before = ListedPairs(list);
  for (std::size_t k = 0; k < before.size(); k += 3) {
    const Vec3 xi(1e-9 * k, -2e-9, 3e-9 * (k % 7));
    list.in_contact()[k] = 1;
    list.tangential_displacement_m()[k] = xi;
    marked.emplace_back(before[k].first, before[k].second, xi);
  }
  // Move every particle a little (keeping the marked pairs within the cut-off) and rebuild.
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (auto& x : p.x) x += 0.2 * kSkin_m * Vec3(u(rng), u(rng), u(rng));
  list.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(6e-3), kSkin_m, 2);
  EXPECT_EQ(list.builds(), 2);
  std::size_t carried = 0, touching = 0;
  for (const auto& [i, j, xi] : marked) {
    const std::int64_t k = list.Find(i, j);
    if (k < 0) continue;  // moved out of range: its history may go
    ++carried;
    EXPECT_EQ(list.in_contact()[static_cast<std::size_t>(k)], 1) << i << "," << j;
    EXPECT_EQ(list.tangential_displacement_m()[static_cast<std::size_t>(k)], xi) << i << "," << j;
  }
  for (const std::uint8_t t : list.in_contact()) touching += t;
  EXPECT_GT(carried, marked.size() * 9 / 10);
  EXPECT_EQ(touching, carried) << "pairs not marked must start without history";
}

TEST(NeighborList, RenumberFollowsTheParticlesAndFlipsSwappedPairs) {
  Packing p = RandomPacking(200, 5e-3, 0.5e-3, 0.5e-3, 31);
  NeighborList list;
  list.Build(p.x, p.r, Vec3::Zero(), Vec3::Constant(5e-3), kSkin_m, 1);
  const Pairs pairs = ListedPairs(list);
  ASSERT_GT(pairs.size(), 20u);
  std::vector<std::tuple<std::uint32_t, std::uint32_t, Vec3>> marked;  // original (i, j), xi
  for (std::size_t k = 0; k < pairs.size(); k += 2) {
    const Vec3 xi(1e-9 * (k + 1), 2e-9, -1e-9 * (k % 5));
    list.in_contact()[k] = 1;
    list.tangential_displacement_m()[k] = xi;
    marked.emplace_back(pairs[k].first, pairs[k].second, xi);
  }
  // Reverse the order: new index k holds old particle n-1-k, so every pair swaps roles.
  const auto n = static_cast<std::uint32_t>(p.x.size());
  std::vector<std::uint32_t> old_index(n);
  for (std::uint32_t k = 0; k < n; ++k) old_index[k] = n - 1 - k;
  std::vector<Vec3> x(n);
  std::vector<double> r(n);
  for (std::uint32_t k = 0; k < n; ++k) {
    x[k] = p.x[old_index[k]];
    r[k] = p.r[old_index[k]];
  }
  list.Renumber(old_index);
  EXPECT_FALSE(list.NeedsRebuild(x)) << "the build positions must follow the renumbering";
  list.Build(x, r, Vec3::Zero(), Vec3::Constant(5e-3), kSkin_m, 1);
  EXPECT_TRUE(ListedPairs(list) == BruteForcePairs(x, r, kSkin_m));
  for (const auto& [i, j, xi] : marked) {
    const std::uint32_t a = n - 1 - j, b = n - 1 - i;  // new indices, a < b
    const std::int64_t k = list.Find(a, b);
    ASSERT_GE(k, 0);
    EXPECT_EQ(list.in_contact()[static_cast<std::size_t>(k)], 1);
    // xi belongs to (i relative to j); with the roles swapped it changes sign.
    EXPECT_EQ(list.tangential_displacement_m()[static_cast<std::size_t>(k)], Vec3(-xi));
  }
  std::size_t touching = 0;
  for (const std::uint8_t t : list.in_contact()) touching += t;
  EXPECT_EQ(touching, marked.size());
}

// ---- the history inside a running simulation -------------------------------

// An oblique impact of two spheres with friction (the Mindlin spring loads
// and unloads during the contact). Returns the final velocities and spins.
std::vector<Vec3> ObliqueImpact(double skin_m, int sort_every_builds, bool swap_order) {
  SimulationOptions o;
  o.gravity_m_per_s2 = 0.0;
  o.particle_particle = ContactLaw{0.8, 0.5};
  o.skin_m = skin_m;
  o.sort_every_builds = sort_every_builds;
  o.time_step_s = 2e-7;
  ParticleArrays p;
  const double r = 0.5e-3, z = 20e-3;
  const Vec3 a(-r - 1e-6, 0.0, z), b(r + 1e-6, 0.3 * r, z);  // offset: oblique
  p.Add(swap_order ? b : a, r, 950.0);
  p.Add(swap_order ? a : b, r, 950.0);
  p.velocity_m_per_s[swap_order ? 1 : 0] = Vec3(0.3, 0.02, 0.0);
  p.velocity_m_per_s[swap_order ? 0 : 1] = Vec3(-0.3, -0.02, 0.0);
  Simulation sim(o, std::move(p));
  sim.Run(500);  // the contact lasts ~200 steps
  EXPECT_EQ(sim.Diagnostics().collisions.particle_impacts, 1);
  EXPECT_EQ(sim.Diagnostics().particle_contacts, 0) << "still touching";
  if (skin_m < 1e-5) {
    EXPECT_GT(sim.neighbor_list().builds(), 100) << "expected a rebuild at almost every step";
  } else {
    EXPECT_EQ(sim.neighbor_list().builds(), 1) << "expected no rebuild";
  }
  std::vector<Vec3> out(4);
  const auto& q = sim.particles();
  for (std::size_t k = 0; k < 2; ++k) {
    // Report by creation order of the unswapped layout: sphere at a first.
    const std::size_t slot = (q.id[k] == 0) != swap_order ? 0 : 1;
    out[slot] = q.velocity_m_per_s[k];
    out[2 + slot] = q.angular_velocity_rad_per_s[k];
  }
  return out;
}

TEST(NeighborListInSimulation, FrictionalContactIsUnchangedByRebuildsDuringIt) {
  // The pair's Mindlin spring must survive the list being rebuilt (and the
  // particles renumbered) in the middle of the contact.
  const std::vector<Vec3> reference = ObliqueImpact(1e-4, 0, false);
  ASSERT_GT(reference[2].norm(), 1.0) << "friction should have spun the spheres";
  const double scale_v = reference[0].norm(), scale_w = reference[2].norm();
  // Relative rounding: the same sums in the same or mirrored order.
  constexpr double kSameOpsRelTol = 1e-12;
  for (const auto& [sort, swap] : {std::pair{0, false}, std::pair{1, false}, std::pair{1, true}}) {
    const std::vector<Vec3> rebuilt = ObliqueImpact(2e-7, sort, swap);
    for (std::size_t k = 0; k < 4; ++k) {
      const double scale = k < 2 ? scale_v : scale_w;
      EXPECT_LT((rebuilt[k] - reference[k]).norm(), kSameOpsRelTol * scale)
          << "sort_every_builds " << sort << ", swapped " << swap << ", entry " << k;
    }
  }
}

}  // namespace
}  // namespace tribo::dem
