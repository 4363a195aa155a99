// The bed-config TOML reader (bed_config.hpp): a schema of the allowed keys per table,
// type checks with file:line messages, then the library's own Validate().
#include "tribo/dem/bed_config.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <toml++/toml.h>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {

namespace {

// The tables and keys a simulate config may hold.
const std::map<std::string, std::set<std::string>>& Schema() {
  static const std::map<std::string, std::set<std::string>> schema = [] {
  std::map<std::string, std::set<std::string>> schema = {
      {"particles",
       {"count", "mass_loading_g", "radius_m", "radius_min_m", "radius_max_m", "density_kg_per_m3",
        "young_modulus_Pa", "poisson_ratio"}},
      {"wall", {"young_modulus_Pa", "poisson_ratio"}},
      {"contact.particle_particle", {"restitution", "friction"}},
      {"contact.particle_wall", {"restitution", "friction"}},
      {"contact.capillary",
       {"enabled", "relative_humidity_percent", "surface_tension_N_per_m", "molar_volume_m3_per_mol",
        "temperature_K", "contact_angle_particle_deg", "contact_angle_wall_deg", "asperity_height_m"}},
      {"container", {"radius_m", "height_m"}},
      {"vibration", {"amplitude_m", "frequency_Hz"}},
      {"run",
       {"time_step_s", "settle_time_s", "vibration_time_s", "gravity_m_per_s2", "skin_m",
        "max_impact_speed_m_per_s", "max_time_step_fraction", "threads", "sort_every_builds"}},
      {"insertion",
       {"method", "file", "z_min_m", "z_max_m", "wall_clearance_m", "min_gap_m", "seed",
        "max_attempts"}},
      {"output",
       {"directory", "sample_interval_s", "snapshot_interval_s", "plot", "charge_histogram_bins",
        "charge_histogram_limit_C", "checkpoint_interval_s"}},
      {"charging",
       {"enabled", "work_function_difference_eV", "relative_humidity_percent", "humidity_curve",
        "cutoff_distance_m", "acceleration",
        "wall_relative_permittivity", "grounded_wall", "particle_real_young_modulus_Pa",
        "wall_real_young_modulus_Pa", "area_exponent", "wall_charge_field",
        "particle_field", "wall_patch_size_m",
        "electrostatic_forces", "field_update_interval_steps", "near_field_margin_m",
        "charge_update_interval_steps", "direct_contact_field", "field_refresh_charge_ratio",
        "field_refresh_tolerance", "field_solver"}},
      // A sub-table: its name is also a key of [charging].
      {"charging.humidity_curve", {"rh_percent", "work_function_difference_eV"}},
  };
  // The charge mechanisms' tables, from their registry: [charging.<keyword>]
  // with enabled, each parameter, and for those that may depend on humidity
  // rh_percent (a table's points) and <name>_rh_scale_percent (an exponential law).
  for (const auto& spec : dem::MechanismRegistry()) {
    schema["charging"].insert(spec.keyword);
    auto& keys = schema["charging." + spec.keyword];
    keys.insert("enabled");
    for (const auto& p : spec.parameters) {
      keys.insert(p.name);
      if (p.humidity_dependent) {
        keys.insert("rh_percent");
        keys.insert(p.name + "_rh_scale_percent");
      }
    }
  }
  return schema;
  }();
  return schema;
}

std::string Join(const std::set<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

class Reader {
 public:
  Reader(std::string file, toml::table root) : file_(std::move(file)), root_(std::move(root)) {}

  std::string Where(const toml::node* node) const {
    std::ostringstream out;
    out << file_;
    if (node && node->source().begin.line > 0) out << ":" << node->source().begin.line;
    return out.str();
  }

  [[noreturn]] void Fail(const std::string& dotted, const std::string& message) const {
    throw ConfigError(Where(Find(dotted)) + ": " + message);
  }

  const toml::node* Find(const std::string& dotted) const {
    return root_.at_path(dotted).node();
  }

  // Rejects unknown tables and keys.
  void CheckKeys() const {
    std::set<std::string> tables;
    // Top-level tables; those within [charging] are listed as its keys.
    for (const auto& [name, keys] : Schema())
      if (name.rfind("charging.", 0) != 0) tables.insert(name);
    for (auto&& [key, node] : root_) {
      const std::string k(key.str());
      if (k == "contact") {
        const toml::table* contact = node.as_table();
        if (!contact) Fail(k, "'contact' must be a table with [contact.particle_particle] and [contact.particle_wall]");
        for (auto&& [sub, subnode] : *contact) CheckTable("contact." + std::string(sub.str()), subnode, tables);
      } else {
        CheckTable(k, node, tables);
      }
    }
  }

  template <typename T>
  T Get(const std::string& dotted, T fallback) {
    const toml::node* node = Find(dotted);
    if (!node) return fallback;
    Record(dotted, *node);
    if constexpr (std::is_same_v<T, bool>) {
      if (auto v = node->value_exact<bool>()) return *v;
      Fail(dotted, dotted + " must be true or false");
    } else if constexpr (std::is_same_v<T, std::string>) {
      if (auto v = node->value_exact<std::string>()) return *v;
      Fail(dotted, dotted + " must be a string");
    } else if constexpr (std::is_integral_v<T>) {
      if (auto v = node->value_exact<std::int64_t>()) {
        if (*v < static_cast<std::int64_t>(std::numeric_limits<T>::min()) ||
            *v > static_cast<std::int64_t>(std::numeric_limits<T>::max()))
          Fail(dotted, dotted + " must be an integer in [" + std::to_string(std::numeric_limits<T>::min()) +
                           ", " + std::to_string(std::numeric_limits<T>::max()) + "]; got " + Text(*node));
        return static_cast<T>(*v);
      }
      Fail(dotted, dotted + " must be an integer; got " + Text(*node));
    } else {
      if (node->is_integer() || node->is_floating_point()) return *node->value<double>();
      Fail(dotted, dotted + " must be a number; got " + Text(*node));
    }
  }

  // An array of numbers (integers accepted), or nullopt when the key is absent.
  std::optional<std::vector<double>> GetNumbers(const std::string& dotted) {
    const toml::node* node = Find(dotted);
    if (!node) return std::nullopt;
    Record(dotted, *node);
    const toml::array* array = node->as_array();
    if (!array) Fail(dotted, dotted + " must be an array of numbers; got " + Text(*node));
    std::vector<double> values;
    for (std::size_t k = 0; k < array->size(); ++k) {
      const toml::node& v = (*array)[k];
      if (!v.is_integer() && !v.is_floating_point())
        Fail(dotted, dotted + " must be an array of numbers; got " + Text(v) + " (entry " + std::to_string(k + 1) + ")");
      values.push_back(*v.value<double>());
    }
    return values;
  }

  // A key the config must give; `what` says what it is and its range.
  template <typename T>
  T Require(const std::string& dotted, const std::string& what) {
    if (!Find(dotted)) throw ConfigError(file_ + ": missing key " + dotted + " (" + what + ")");
    return Get<T>(dotted, T{});
  }

  const dem::RunAttributes& attributes() const { return attributes_; }
  const std::map<std::string, int>& key_lines() const { return key_lines_; }

 private:
  void CheckTable(const std::string& name, const toml::node& node,
                  const std::set<std::string>& tables) const {
    const auto it = Schema().find(name);
    if (it == Schema().end()) {
      throw ConfigError(Where(&node) + ": unknown table [" + name + "]; allowed: " + Join(tables));
    }
    const toml::table* t = node.as_table();
    if (!t) throw ConfigError(Where(&node) + ": '" + name + "' must be a table [" + name + "]");
    for (auto&& [key, value] : *t) {
      if (!it->second.count(std::string(key.str()))) {
        throw ConfigError(Where(&value) + ": unknown key '" + std::string(key.str()) + "' in [" +
                          name + "]; allowed: " + Join(it->second));
      }
      const std::string sub = name + "." + std::string(key.str());
      if (Schema().count(sub)) CheckTable(sub, value, tables);
    }
  }

  static std::string Text(const toml::node& node) {
    std::ostringstream out;
    node.visit([&](auto&& v) { out << v; });
    return out.str();
  }

  void Record(const std::string& dotted, const toml::node& node) {
    attributes_.emplace_back("config." + dotted, Text(node));
    if (node.source().begin.line > 0) key_lines_[dotted] = static_cast<int>(node.source().begin.line);
  }

  std::string file_;
  toml::table root_;
  dem::RunAttributes attributes_;
  std::map<std::string, int> key_lines_;
};

// Delta phi directly (charging.work_function_difference_eV) or from the
// relative humidity through a tabulated curve; exactly one of the two.
void ReadWorkFunctionDifference(Reader& in, BedConfig& c) {
  auto& ch = c.simulation.charging;
  const bool has_dphi = in.Find("charging.work_function_difference_eV") != nullptr;
  const bool has_rh = in.Find("charging.relative_humidity_percent") != nullptr;
  const bool has_curve = in.Find("charging.humidity_curve") != nullptr;
  if (has_dphi && has_rh)
    in.Fail("charging.work_function_difference_eV",
            "give either charging.work_function_difference_eV (Delta phi in eV) or "
            "charging.relative_humidity_percent with a [charging.humidity_curve], not both");
  if (has_rh && !has_curve)
    in.Fail("charging.relative_humidity_percent",
            "charging.relative_humidity_percent needs a [charging.humidity_curve] table with rh_percent and "
            "work_function_difference_eV");
  if (has_curve && !has_rh)
    in.Fail("charging.humidity_curve",
            "[charging.humidity_curve] is used only with charging.relative_humidity_percent; give the relative "
            "humidity or remove the curve");
  if (ch.enabled && !has_dphi && !has_rh)
    in.Fail("charging.enabled",
            "charging.enabled = true needs charging.work_function_difference_eV (Delta phi in eV) or "
            "charging.relative_humidity_percent with a [charging.humidity_curve]");
  if (has_dphi) {
    ch.work_function_difference_eV = in.Get<double>("charging.work_function_difference_eV", 0.0);
    return;
  }
  if (!has_rh) return;
  const double rh = in.Get<double>("charging.relative_humidity_percent", 0.0);
  if (!(rh >= 0.0 && rh <= 100.0)) {
    std::ostringstream out;
    out << "charging.relative_humidity_percent must be in [0, 100]; got " << rh;
    in.Fail("charging.relative_humidity_percent", out.str());
  }
  const auto points = in.GetNumbers("charging.humidity_curve.rh_percent");
  const auto values = in.GetNumbers("charging.humidity_curve.work_function_difference_eV");
  if (!points)
    in.Fail("charging.humidity_curve",
            "missing key charging.humidity_curve.rh_percent (RH points in %, strictly increasing in [0, 100])");
  if (!values)
    in.Fail("charging.humidity_curve",
            "missing key charging.humidity_curve.work_function_difference_eV (Delta phi in eV at each "
            "rh_percent)");
  if (const std::string m = dem::HumidityCurve::Validate(*points, *values); !m.empty())
    in.Fail(m.substr(0, m.find(' ')), m);
  dem::HumidityCurve curve(*points, *values);
  try {
    ch.work_function_difference_eV = curve.Evaluate(rh);
  } catch (const ConfigError& e) {
    in.Fail("charging.relative_humidity_percent", e.what());  // RH outside the tabulated range
  }
  c.relative_humidity_percent = rh;
  c.humidity_curve = std::move(curve);
}

// [contact.capillary]: liquid bridges to the walls at the run's humidity,
// contact.capillary.relative_humidity_percent or else the charging's.
void ReadCapillary(Reader& in, BedConfig& c) {
  auto& cap = c.simulation.capillary;
  const std::string t = "contact.capillary.";
  cap.enabled = in.Get<bool>(t + "enabled", cap.enabled);
  cap.surface_tension_N_per_m = in.Get<double>(t + "surface_tension_N_per_m", cap.surface_tension_N_per_m);
  cap.molar_volume_m3_per_mol = in.Get<double>(t + "molar_volume_m3_per_mol", cap.molar_volume_m3_per_mol);
  cap.temperature_K = in.Get<double>(t + "temperature_K", cap.temperature_K);
  cap.contact_angle_particle_deg = in.Get<double>(t + "contact_angle_particle_deg", cap.contact_angle_particle_deg);
  cap.contact_angle_wall_deg = in.Get<double>(t + "contact_angle_wall_deg", cap.contact_angle_wall_deg);
  cap.asperity_height_m = in.Get<double>(t + "asperity_height_m", cap.asperity_height_m);
  const bool has_own = in.Find(t + "relative_humidity_percent") != nullptr;
  if (has_own) {
    c.simulation.relative_humidity_percent = in.Get<double>(t + "relative_humidity_percent", 0.0);
  } else if (c.relative_humidity_percent) {
    c.simulation.relative_humidity_percent = *c.relative_humidity_percent;
  } else if (cap.enabled) {
    in.Fail(t + "enabled",
            "contact.capillary.enabled = true needs the air's humidity: contact.capillary.relative_humidity_percent "
            "or charging.relative_humidity_percent (in %, [0, 100])");
  }
  if (has_own && c.relative_humidity_percent && *c.relative_humidity_percent != c.simulation.relative_humidity_percent)
    in.Fail(t + "relative_humidity_percent",
            "contact.capillary.relative_humidity_percent differs from charging.relative_humidity_percent; the "
            "bed has one humidity (give it once)");
}

// The [charging.<keyword>] tables of the charge mechanisms: each parameter a
// number, an array over the table's rh_percent, or a value at RH 0 with
// <name>_rh_scale_percent (value exp(-RH / scale)); resolved at the run's
// humidity into simulation.charging.mechanisms.
void ReadMechanisms(Reader& in, BedConfig& c) {
  for (const auto& spec : dem::MechanismRegistry()) {
    const std::string table = "charging." + spec.keyword;
    if (!in.Find(table)) continue;
    if (!in.Get<bool>(table + ".enabled", true)) continue;
    if (!c.simulation.charging.enabled)
      in.Fail(table, "[" + table + "] (" + spec.title + ") needs charging.enabled = true");
    dem::MechanismSetting setting{spec.keyword, {}};
    const auto rh = in.GetNumbers(table + ".rh_percent");
    for (const auto& p : spec.parameters) {
      const std::string key = table + "." + p.name;
      const std::string scale_key = key + "_rh_scale_percent";
      const toml::node* node = in.Find(key);
      if (node && node->is_array()) {
        if (!p.humidity_dependent)
          in.Fail(key, key + " must be one number (it does not depend on humidity); got an array");
        auto values = in.GetNumbers(key);
        if (!rh)
          in.Fail(key, key + " is an array: it needs " + table + ".rh_percent, the humidities of its values");
        if (rh->size() != values->size())
          in.Fail(key, key + " must have as many values as " + table + ".rh_percent (" + std::to_string(rh->size()) +
                           "); got " + std::to_string(values->size()));
        for (std::size_t k = 0; k < rh->size(); ++k) {
          if (!((*rh)[k] >= 0.0 && (*rh)[k] <= 100.0) || (k > 0 && !((*rh)[k] > (*rh)[k - 1])))
            in.Fail(table + ".rh_percent", table + ".rh_percent must be strictly increasing in [0, 100]");
        }
        setting.parameters.push_back(dem::HumidityDependent::Table(*rh, *values));
      } else {
        const double value = in.Get<double>(key, p.default_value);
        if (in.Find(scale_key)) {
          const double scale = in.Get<double>(scale_key, 0.0);
          if (!(scale > 0.0) || !std::isfinite(scale)) {
            std::ostringstream out;
            out << scale_key << " must be > 0 (RH_0 in %: " << p.name << " exp(-RH / RH_0)); got " << scale;
            in.Fail(scale_key, out.str());
          }
          setting.parameters.push_back(dem::HumidityDependent::Exponential(value, scale));
        } else {
          setting.parameters.push_back(dem::HumidityDependent::Constant(value));
        }
      }
    }
    if (const std::string m = dem::ValidateMechanismSetting(setting); !m.empty()) in.Fail(m.substr(0, m.find(' ')), m);
    bool constant = true;
    for (const auto& law : setting.parameters) constant = constant && law.is_constant();
    if (!constant && !c.relative_humidity_percent)
      in.Fail(table, "[" + table + "] gives a parameter that depends on humidity: it needs "
                     "charging.relative_humidity_percent (with a [charging.humidity_curve])");
    c.mechanisms.push_back(std::move(setting));
  }
  try {
    c.simulation.charging.mechanisms = dem::MakeSubModels(c.mechanisms, c.relative_humidity_percent.value_or(0.0));
  } catch (const ConfigError& e) {
    in.Fail("charging.relative_humidity_percent", std::string("charging.relative_humidity_percent: ") + e.what());
  }
}

// insertion.count from particles.mass_loading_g: the nearest integer to the
// mass over the mean sphere mass of the radius distribution, at least 1.
void CountFromMass(Reader& in, BedConfig& c) {
  const double density = c.simulation.particle_material.density_kg_per_m3;
  const double r_min = c.insertion.radius_min_m, r_max = c.insertion.radius_max_m;
  const bool valid = density > 0.0 && std::isfinite(density) && r_min > 0.0 && r_max >= r_min &&
                     std::isfinite(r_max);
  // An invalid density or radius is reported by the range checks that follow.
  c.mean_sphere_mass_kg = valid ? dem::MeanSphereMass_kg(r_min, r_max, density) : 0.0;
  if (!c.mass_loading_g) return;
  const double mass_g = *c.mass_loading_g;
  if (!(mass_g > 0.0) || !std::isfinite(mass_g)) {
    std::ostringstream out;
    out << "particles.mass_loading_g must be > 0 and finite; got " << mass_g;
    in.Fail("particles.mass_loading_g", out.str());
  }
  if (!valid) {
    c.insertion.count = 1;
    return;
  }
  const double spheres = 1e-3 * mass_g / c.mean_sphere_mass_kg;
  constexpr double kMaxSpheres = 4294967295.0;  // the simulation indexes spheres with 32 bits
  if (!(spheres < kMaxSpheres + 0.5)) {
    std::ostringstream out;
    out << "particles.mass_loading_g must be at most " << kMaxSpheres * c.mean_sphere_mass_kg * 1e3
        << " g (2^32 - 1 spheres of mean mass " << c.mean_sphere_mass_kg << " kg); got " << mass_g;
    in.Fail("particles.mass_loading_g", out.str());
  }
  c.insertion.count = std::max<std::int64_t>(1, std::llround(spheres));
}

}  // namespace

BedConfig ReadBedConfig(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw ConfigError(path + ": cannot open the config file (" +
                      (std::filesystem::exists(path, ec) ? "not a regular file" : "no such file") + ")");
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    std::ostringstream out;
    out << path;
    if (e.source().begin.line > 0) out << ":" << e.source().begin.line;
    out << ": not valid TOML: " << e.description();
    throw ConfigError(out.str());
  } catch (const std::exception& e) {
    throw ConfigError(path + ": cannot read the config: " + e.what());
  }
  Reader in(path, std::move(root));
  in.CheckKeys();

  BedConfig c;
  c.source_path = path;
  {
    std::ifstream bytes(path, std::ios::binary);
    std::ostringstream text;
    text << bytes.rdbuf();
    c.source_text = text.str();
  }
  auto& s = c.simulation;
  auto& ins = c.insertion;

  // The bed is given by its number of spheres or by its mass (the count then
  // follows from the radius distribution below).
  const bool has_count = in.Find("particles.count") != nullptr;
  const bool has_mass = in.Find("particles.mass_loading_g") != nullptr;
  if (has_count && has_mass)
    in.Fail("particles.count",
            "give either particles.count (number of spheres) or particles.mass_loading_g (bed mass), not both");
  if (!has_count && !has_mass)
    throw ConfigError(path + ": missing key particles.count (number of spheres, integer >= 1; or "
                      "particles.mass_loading_g, bed mass in g, > 0)");
  if (has_count) ins.count = in.Get<std::int64_t>("particles.count", ins.count);
  if (has_mass) c.mass_loading_g = in.Get<double>("particles.mass_loading_g", 0.0);
  const bool has_radius = in.Find("particles.radius_m") != nullptr;
  const bool has_range =
      in.Find("particles.radius_min_m") != nullptr || in.Find("particles.radius_max_m") != nullptr;
  if (has_radius && has_range)
    in.Fail("particles.radius_m",
            "give either particles.radius_m (monodisperse) or particles.radius_min_m and "
            "particles.radius_max_m (polydisperse), not both");
  if (!has_radius && !has_range)
    throw ConfigError(path + ": missing key particles.radius_m (sphere radius in m, > 0; or "
                      "particles.radius_min_m and particles.radius_max_m for a polydisperse bed)");
  c.radius_m = in.Get<double>("particles.radius_m", c.radius_m);
  ins.radius_min_m = in.Get<double>("particles.radius_min_m", c.radius_m);
  ins.radius_max_m = in.Get<double>("particles.radius_max_m", has_range ? ins.radius_min_m : c.radius_m);
  if (has_range) c.radius_m = ins.radius_max_m;
  s.particle_material.density_kg_per_m3 =
      in.Require<double>("particles.density_kg_per_m3", "sphere density in kg/m^3, > 0");
  s.particle_material.young_modulus_Pa =
      in.Require<double>("particles.young_modulus_Pa", "simulated Young's modulus in Pa, > 0");
  s.particle_material.poisson_ratio = in.Require<double>("particles.poisson_ratio", "in [0, 0.5)");
  s.wall_material.young_modulus_Pa = in.Require<double>("wall.young_modulus_Pa", "glass Young's modulus in Pa, > 0");
  s.wall_material.poisson_ratio = in.Require<double>("wall.poisson_ratio", "in [0, 0.5)");
  s.particle_particle.restitution =
      in.Require<double>("contact.particle_particle.restitution", "coefficient of restitution, in (0, 1]");
  s.particle_particle.friction = in.Require<double>("contact.particle_particle.friction", "sliding friction, >= 0");
  s.particle_wall.restitution =
      in.Require<double>("contact.particle_wall.restitution", "coefficient of restitution, in (0, 1]");
  s.particle_wall.friction = in.Require<double>("contact.particle_wall.friction", "sliding friction, >= 0");
  s.container.radius_m = in.Require<double>("container.radius_m", "inner radius in m, > 0");
  s.container.height_m = in.Require<double>("container.height_m", "lid height in m, > 0");
  s.vibration.amplitude_m = in.Require<double>("vibration.amplitude_m", "A in m, >= 0");
  s.vibration.frequency_Hz = in.Require<double>("vibration.frequency_Hz", "f in Hz, > 0");
  s.time_step_s = in.Require<double>("run.time_step_s", "in s, at most run.max_time_step_fraction of the Hertz contact time");
  c.settle_time_s = in.Get<double>("run.settle_time_s", c.settle_time_s);
  c.vibration_time_s = in.Require<double>("run.vibration_time_s", "simulated vibration time in s, >= 0");
  s.gravity_m_per_s2 = in.Get<double>("run.gravity_m_per_s2", s.gravity_m_per_s2);
  s.skin_m = in.Get<double>("run.skin_m", s.skin_m);
  s.max_impact_speed_m_per_s = in.Get<double>("run.max_impact_speed_m_per_s", s.max_impact_speed_m_per_s);
  s.max_time_step_fraction = in.Get<double>("run.max_time_step_fraction", s.max_time_step_fraction);
  s.sort_every_builds = in.Get<int>("run.sort_every_builds", s.sort_every_builds);
  const int threads = in.Get<int>("run.threads", 0);
  if (threads < 0) in.Fail("run.threads", "run.threads must be >= 0 (0: all cores); got " + std::to_string(threads));
  s.num_threads = threads == 0 ? omp_get_max_threads() : threads;

  auto& ch = s.charging;
  ch.enabled = in.Get<bool>("charging.enabled", ch.enabled);
  ReadWorkFunctionDifference(in, c);
  ReadCapillary(in, c);
  ch.cutoff_distance_m = in.Get<double>("charging.cutoff_distance_m", ch.cutoff_distance_m);
  ch.acceleration = in.Get<double>("charging.acceleration", ch.acceleration);
  ch.wall_relative_permittivity = in.Get<double>("charging.wall_relative_permittivity", ch.wall_relative_permittivity);
  ch.grounded_wall = in.Get<bool>("charging.grounded_wall", ch.grounded_wall);
  ch.particle_real_young_modulus_Pa =
      in.Get<double>("charging.particle_real_young_modulus_Pa", ch.particle_real_young_modulus_Pa);
  ch.wall_real_young_modulus_Pa =
      in.Get<double>("charging.wall_real_young_modulus_Pa", s.wall_material.young_modulus_Pa);
  ch.area_exponent = in.Get<double>("charging.area_exponent", ch.area_exponent);
  ch.wall_charge_field = in.Get<bool>("charging.wall_charge_field", ch.wall_charge_field);
  ch.particle_field = in.Get<bool>("charging.particle_field", ch.particle_field);
  ch.electrostatic_forces = in.Get<bool>("charging.electrostatic_forces", ch.electrostatic_forces);
  ch.field_update_interval_steps =
      in.Get<int>("charging.field_update_interval_steps", ch.field_update_interval_steps);
  ch.near_field_margin_m = in.Get<double>("charging.near_field_margin_m", ch.near_field_margin_m);
  ch.charge_update_interval_steps =
      in.Get<int>("charging.charge_update_interval_steps", ch.charge_update_interval_steps);
  ch.direct_contact_field = in.Get<bool>("charging.direct_contact_field", ch.direct_contact_field);
  ch.field_refresh_charge_ratio =
      in.Get<double>("charging.field_refresh_charge_ratio", ch.field_refresh_charge_ratio);
  ch.field_refresh_tolerance = in.Get<double>("charging.field_refresh_tolerance", ch.field_refresh_tolerance);
  {
    const std::string solver = in.Get<std::string>("charging.field_solver", "barnes_hut");
    if (solver == "barnes_hut")
      ch.field_solver = dem::ParticleFieldSolver::kBarnesHut;
    else if (solver == "p3m")
      ch.field_solver = dem::ParticleFieldSolver::kP3M;
    else
      in.Fail("charging.field_solver",
              "charging.field_solver must be \"barnes_hut\" or \"p3m\"; got \"" + solver + "\"");
  }
  s.wall_mesh.patch_size_m = in.Get<double>("charging.wall_patch_size_m", s.wall_mesh.patch_size_m);
  ReadMechanisms(in, c);

  c.insertion_method = in.Get<std::string>("insertion.method", c.insertion_method);
  if (c.insertion_method != "random" && c.insertion_method != "file")
    in.Fail("insertion.method", "insertion.method must be \"random\" or \"file\"; got \"" + c.insertion_method + "\"");
  c.particle_file = in.Get<std::string>("insertion.file", "");
  if (c.insertion_method == "file") {
    if (c.particle_file.empty()) in.Fail("insertion.method", "insertion.method = \"file\" needs insertion.file");
    if (has_mass)
      in.Fail("particles.mass_loading_g",
              "particles.mass_loading_g needs insertion.method = \"random\" (a particle file sets the spheres "
              "itself; give particles.count)");
    if (has_range) in.Fail("particles.radius_min_m", "a particle file sets its own radii: use particles.radius_m");
    const std::filesystem::path file(c.particle_file);
    if (file.is_relative())
      c.particle_file = (std::filesystem::path(path).parent_path() / file).lexically_normal().string();
  }
  if (c.insertion_method == "random") CountFromMass(in, c);
  ins.z_min_m = in.Get<double>("insertion.z_min_m", ins.z_min_m);
  ins.z_max_m = in.Get<double>("insertion.z_max_m", ins.z_max_m);
  ins.wall_clearance_m = in.Get<double>("insertion.wall_clearance_m", ins.wall_clearance_m);
  ins.min_gap_m = in.Get<double>("insertion.min_gap_m", ins.min_gap_m);
  const auto seed = in.Get<std::int64_t>("insertion.seed", static_cast<std::int64_t>(ins.seed));
  if (seed < 0) in.Fail("insertion.seed", "insertion.seed must be >= 0; got " + std::to_string(seed));
  ins.seed = static_cast<std::uint64_t>(seed);
  ins.max_attempts = in.Get<std::int64_t>("insertion.max_attempts", ins.max_attempts);

  c.output.directory = in.Require<std::string>("output.directory", "results folder, relative to the config file");
  c.output.sample_interval_s = in.Get<double>("output.sample_interval_s", c.output.sample_interval_s);
  c.output.snapshot_interval_s = in.Get<double>("output.snapshot_interval_s", c.output.snapshot_interval_s);
  c.output.plot = in.Get<bool>("output.plot", c.output.plot);
  c.output.charge_histogram_bins = in.Get<int>("output.charge_histogram_bins", c.output.charge_histogram_bins);
  c.output.charge_histogram_limit_C = in.Get<double>("output.charge_histogram_limit_C", c.output.charge_histogram_limit_C);
  c.output.checkpoint_interval_s = in.Get<double>("output.checkpoint_interval_s", c.output.checkpoint_interval_s);
  if (!std::filesystem::path(c.output.directory).is_absolute())
    c.output.directory = (std::filesystem::path(path).parent_path() / c.output.directory).lexically_normal().string();

  // Range checks: the library's messages start with the dotted key, which
  // locates the line in the file.
  std::string message;
  auto range = [&](const char* key, double value, bool ok, const char* allowed) {
    if (message.empty() && !ok) {
      std::ostringstream out;
      out << key << " must be " << allowed << "; got " << value;
      message = out.str();
    }
  };
  // Durations become step counts: finite and at most 1e12 steps.
  const double max_time = 1e12 * s.time_step_s;
  range("particles.radius_m", c.radius_m, c.radius_m > 0.0 && std::isfinite(c.radius_m), "> 0");
  if (message.empty()) message = s.Validate();
  if (message.empty() && c.insertion_method == "random") {
    message = ins.Validate(s.container);
    // A monodisperse bed gives radius_m only: report it under that name.
    if (!has_range) {
      for (const char* derived : {"particles.radius_min_m", "particles.radius_max_m"}) {
        for (auto at = message.find(derived); at != std::string::npos; at = message.find(derived))
          message.replace(at, std::string(derived).size(), "particles.radius_m");
      }
    }
  }
  range("run.settle_time_s", c.settle_time_s, c.settle_time_s >= 0.0 && c.settle_time_s <= max_time,
        "finite, >= 0 and at most 1e12 time steps");
  range("run.vibration_time_s", c.vibration_time_s,
        c.vibration_time_s >= 0.0 && c.vibration_time_s <= max_time,
        "finite, >= 0 and at most 1e12 time steps");
  range("output.sample_interval_s", c.output.sample_interval_s,
        c.output.sample_interval_s >= s.time_step_s && std::isfinite(c.output.sample_interval_s),
        "finite and >= run.time_step_s");
  range("output.snapshot_interval_s", c.output.snapshot_interval_s,
        c.output.snapshot_interval_s == 0.0 ||
            (c.output.snapshot_interval_s >= s.time_step_s && std::isfinite(c.output.snapshot_interval_s)),
        "0 (none) or finite and >= run.time_step_s");
  range("output.checkpoint_interval_s", c.output.checkpoint_interval_s,
        c.output.checkpoint_interval_s >= 0.0 && std::isfinite(c.output.checkpoint_interval_s),
        "0 (none) or finite and > 0 (seconds of wall time)");
  range("output.charge_histogram_bins", c.output.charge_histogram_bins,
        c.output.charge_histogram_bins >= 1 && c.output.charge_histogram_bins <= 100000, "in [1, 100000]");
  range("output.charge_histogram_limit_C", c.output.charge_histogram_limit_C,
        c.output.charge_histogram_limit_C == 0.0 ||
            (c.output.charge_histogram_limit_C > 0.0 && std::isfinite(c.output.charge_histogram_limit_C)),
        "0 (automatic: 2 |q_sat| of the largest sphere) or finite and > 0");
  if (!message.empty()) {
    const std::string key = message.substr(0, message.find(' '));
    in.Fail(key, message);
  }
  c.attributes = in.attributes();
  c.key_lines = in.key_lines();
  c.attributes.emplace_back("config.source_path", path);
  return c;
}

std::string BedConfig::Where(const std::string& dotted_key) const {
  const auto it = key_lines.find(dotted_key);
  return it == key_lines.end() ? source_path : source_path + ":" + std::to_string(it->second);
}

std::string BedConfig::Locate(const std::string& message) const {
  // The key is the first word that looks like table.key (e.g. "run.time_step_s").
  std::istringstream words(message);
  std::string word;
  while (words >> word) {
    while (!word.empty() && !std::isalnum(static_cast<unsigned char>(word.back())) && word.back() != '_')
      word.pop_back();
    if (word.find('.') != std::string::npos && key_lines.count(word)) return Where(word) + ": " + message;
  }
  return source_path + ": " + message;
}

}  // namespace tribo::dem
