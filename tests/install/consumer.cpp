// A program built against an installed tribocal (tests/install/check_install.sh):
// reads a table with tribo::calibration, fits a humidity curve to made-up
// per-humidity values, evaluates a tribo::dem_core humidity curve, and loads
// the bed config given as its argument with dem::ReadBedConfig and runs a few
// DEM steps of that bed.
#include <cmath>
#include <cstdio>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/dem/humidity_curve.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: consumer BED.toml\n");
    return 2;
  }
  const auto table = tribo::calibration::ParseExperimentTable(
      "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.5,10,-4,0.2\n", "consumer.csv");
  std::vector<tribo::calibration::HumidityPoint> points;
  for (const double rh : {10.0, 30.0, 50.0, 70.0, 90.0}) points.push_back({rh, 0.9 - 0.008 * rh, 0.01});
  const auto line = tribo::calibration::FitHumidityCurve(tribo::calibration::CurveForm::kLinear, points);
  const tribo::dem::HumidityCurve curve({0.0, 100.0}, {0.9, 0.1});
  std::printf("rows %zu slope %.6f curve(50) %.3f\n", table.rows.size(), line.parameters[1], curve.Evaluate(50.0));
  if (table.rows.size() != 1 || !(line.parameters[1] < -0.0079 && line.parameters[1] > -0.0081)) return 1;

  // The bed of the config: its packing, then ten steps on one thread.
  tribo::dem::BedConfig config = tribo::dem::ReadBedConfig(argv[1]);
  config.simulation.num_threads = 1;
  tribo::dem::ParticleArrays particles = tribo::dem::InsertRandomPacking(
      config.insertion, config.simulation.container, config.simulation.particle_material.density_kg_per_m3);
  tribo::dem::Simulation simulation(config.simulation, std::move(particles));
  const double start_s = simulation.time_s();
  for (int step = 0; step < 10; ++step) simulation.Step();
  const auto bed = simulation.Diagnostics();
  std::printf("bed %zu spheres, Delta phi %.3f eV, t %.3g s, centre of mass %.4g m\n", simulation.particles().size(),
              config.simulation.charging.work_function_difference_eV, simulation.time_s(),
              bed.centre_of_mass_height_m);
  const bool stepped = std::abs(simulation.time_s() - start_s - 10 * config.simulation.time_step_s) <
                       1e-3 * config.simulation.time_step_s;
  return simulation.particles().size() == static_cast<std::size_t>(config.insertion.count) && stepped &&
                 std::isfinite(bed.centre_of_mass_height_m)
             ? 0
             : 1;
}
