// The mechanics candidates' registry and the runs their grids need
// (mechanics_candidates.hpp).
#include "tribo/calibration/mechanics_candidates.hpp"

#include <algorithm>
#include <cmath>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

namespace {

double WallRestitution(const DemBed& b) { return b.simulation.particle_wall.restitution; }
void SetWallRestitution(DemBed& b, double v) { b.simulation.particle_wall.restitution = v; }
double ParticleRestitution(const DemBed& b) { return b.simulation.particle_particle.restitution; }
void SetParticleRestitution(DemBed& b, double v) { b.simulation.particle_particle.restitution = v; }
// Friction as a factor on the config's two frictions (1: the config's).
double FrictionFactor(const DemBed&) { return 1.0; }
void ScaleFriction(DemBed& b, double v) {
  b.simulation.particle_particle.friction *= v;
  b.simulation.particle_wall.friction *= v;
}
// Capillary bridges: the onset humidity (100 %: none; the config's bed).
double NoOnset(const DemBed&) { return 100.0; }
void SetOnset(DemBed& b, double v) {
  b.simulation.capillary.enabled = true;
  b.simulation.capillary.asperity_height_m = AsperityHeightForOnset_m(b.simulation.capillary, v);
}

}  // namespace

const std::vector<MechanicsSpec>& MechanicsRegistry() {
  static const std::vector<MechanicsSpec> registry = {
      {"wall_restitution", "restitution", "contact.particle_wall.restitution", true, false, false, 0.3, 1.0,
       {0.35, 0.5, 0.65, 0.9},
       "water adsorbed on the glass dissipates more of each impact with the wall: a lower particle-wall restitution "
       "at that humidity lowers the impact speeds and the bed's agitation, which moves the rise of q/m and its "
       "dependence on the mass loading",
       WallRestitution, SetWallRestitution},
      {"particle_restitution", "restitution", "contact.particle_particle.restitution", false, false, false, 0.3, 1.0,
       {0.35, 0.5, 0.65, 0.9},
       "the spheres' restitution differs from the config's: collisions between spheres dissipate more (or less), "
       "which changes how the bed is agitated and so the rise of q/m and its dependence on the mass loading",
       ParticleRestitution, SetParticleRestitution},
      {"friction", "factor", "contact.*.friction", false, true, false, 0.4, 2.5, {0.5, 0.7, 1.4, 2.0},
       "the bed's friction differs from the config's by this factor: sliding and rolling at the contacts change the "
       "bed's circulation and the wall contacts, which moves the rise of q/m and its mass-loading dependence",
       FrictionFactor, ScaleFriction},
      {"capillary_bridges", "onset_rh_percent", "contact.capillary", false, false, true, 0.0, 100.0, {},
       "above an onset humidity water condenses bridges between the spheres and the glass (hydrophilic, where "
       "polyethylene is not): they hold the spheres that touch a wall and change how the bed strikes it, so q/m "
       "departs from the baseline's shape at and above that humidity only",
       NoOnset, SetOnset},
  };
  return registry;
}

const MechanicsSpec* FindMechanics(std::string_view keyword) {
  for (const auto& s : MechanicsRegistry())
    if (s.keyword == keyword) return &s;
  return nullptr;
}

void CheckMechanicsKeywords(const std::vector<std::string>& keywords, const std::string& what) {
  for (const std::string& k : keywords)
    if (!FindMechanics(k)) {
      std::string known;
      for (const auto& s : MechanicsRegistry()) known += (known.empty() ? "" : ", ") + s.keyword;
      throw ConfigError(what + ": no mechanics candidate '" + k + "'; there are " + known);
    }
}

double AsperityHeightForOnset_m(const dem::CapillaryOptions& o, double rh_percent) {
  const double wetting = std::cos(o.contact_angle_particle_deg * dem::kPi / 180.0) +
                         std::cos(o.contact_angle_wall_deg * dem::kPi / 180.0);
  return dem::KelvinRadius_m(rh_percent, o) * wetting;
}

MechanicsGrid PlanMechanicsGrid(const DemBed& bed, const MechanicsSpec& spec, const std::vector<double>& table_rh,
                                const std::map<BedCondition, double>& longest_time_s, std::vector<MechanicsRun>& runs) {
  const std::size_t spec_index = static_cast<std::size_t>(&spec - MechanicsRegistry().data());
  MechanicsGrid g;
  g.keyword = spec.keyword;
  auto add = [&](std::size_t node, std::size_t humidity, double value, double rh) {
    for (const auto& [condition, time] : longest_time_s) {
      MechanicsRun r;
      r.spec = spec_index;
      r.node = node;
      r.humidity = humidity;
      r.condition = condition;
      r.experiment_time_s = time;
      r.bed = bed;  // the config's packing (insertion seed): the shift's reference is on it
      r.rh_percent = rh;
      spec.apply(r.bed, value);
      r.details = "mechanics " + spec.keyword + " " + RoundTripText(value) +
                  (spec.onset ? " at rh_percent " + RoundTripText(rh) : std::string());
      runs.push_back(std::move(r));
    }
  };
  if (spec.onset) {
    if (bed.simulation.capillary.enabled)
      throw ConfigError("mechanics candidate " + spec.keyword +
                        ": the bed's [contact.capillary] is on already; diagnose takes a bed without bridges");
    std::vector<double> rh = table_rh;
    std::sort(rh.begin(), rh.end());
    g.rh_percent = rh;
    // Node k: the onset just below humidity k (the midpoint to the humidity
    // below, or half of the lowest); its bridged bed at humidity k is run
    // with that onset, and serves every node at or below k.
    for (std::size_t k = 0; k < rh.size(); ++k) g.nodes.push_back(k == 0 ? 0.5 * rh[0] : 0.5 * (rh[k - 1] + rh[k]));
    g.response.assign(g.nodes.size(), std::vector<std::map<BedCondition, ChargingResponse>>(rh.size()));
    for (std::size_t k = 0; k < rh.size(); ++k) add(k, k, g.nodes[k], rh[k]);
    return g;
  }
  g.config_value = spec.value_of(bed);
  std::vector<double> nodes = spec.grid;
  nodes.push_back(g.config_value);
  std::sort(nodes.begin(), nodes.end());
  // Nodes within 2 % of the range of the config's value are the config's.
  const double close = 0.02 * (spec.log_scale ? std::log10(spec.upper / spec.lower) : spec.upper - spec.lower);
  auto u = [&](double v) { return spec.log_scale ? std::log10(v) : v; };
  for (const double v : nodes)
    if (v == g.config_value || std::abs(u(v) - u(g.config_value)) > close) g.nodes.push_back(v);
  g.config_node = static_cast<std::size_t>(std::find(g.nodes.begin(), g.nodes.end(), g.config_value) - g.nodes.begin());
  g.response.assign(g.nodes.size(), std::vector<std::map<BedCondition, ChargingResponse>>(1));
  for (std::size_t k = 0; k < g.nodes.size(); ++k)
    if (k != g.config_node) add(k, 0, g.nodes[k], std::numeric_limits<double>::quiet_NaN());
  return g;
}

void FillMechanicsGrids(std::vector<MechanicsGrid>& grids, const std::vector<MechanicsRun>& runs,
                        const std::function<ChargingResponse(const MechanicsRun&)>& respond,
                        const std::map<BedCondition, ChargingResponse>& config) {
  for (const MechanicsRun& r : runs) {
    const std::string& keyword = MechanicsRegistry().at(r.spec).keyword;
    const auto g = std::find_if(grids.begin(), grids.end(), [&](const MechanicsGrid& x) { return x.keyword == keyword; });
    if (g == grids.end() || r.node >= g->response.size() || r.humidity >= g->response[r.node].size())
      throw InputError("mechanics candidate " + keyword + ": a run for a node the grid does not have");
    g->response[r.node][r.humidity][r.condition] = respond(r);
  }
  for (MechanicsGrid& g : grids) g.config_response = config;
}

ChargingResponse SimulateMechanicsRun(const MechanicsRun& run,
                                      const std::function<void(std::int64_t, std::int64_t)>& progress) {
  const std::optional<double> rh = std::isnan(run.rh_percent) ? std::nullopt : std::optional<double>(run.rh_percent);
  const ChargeSeries s = SimulateChargeSeries(run.bed, run.condition, 1.0, run.experiment_time_s, rh, progress);
  return ChargingResponse{s.time_s, s.q_per_m_uC_per_kg};
}

}  // namespace tribo::calibration
