// The identification of the concealed-effect tables (data/concealed/):
// `tribocal diagnose` on a table, its answer read from
// tests/data/concealed/answers.json, and the criteria checked: the
// true mechanisms chosen ("no missing physics detected" for a null or weak
// table), chi^2/dof after the refit in [0.5, 1.6], the held-out error
// reduced, some parameter resolved, and, with the fidelity check, every
// resolved parameter of the corrected answer within 2 standard errors of
// the truth: within its two-standard-error range from the chi^2 profile
// where the diagnosis gives one, else by its standard error (in log10 for
// log-scale parameters). The bed records are kept in
// one folder of the build tree, so the tables share them.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "simulate_test_support.hpp"

namespace tribo::app::testing {

inline double TruthAt(const nlohmann::json& law, double rh) {
  if (law.contains("value")) return law["value"].get<double>();
  if (law.contains("rh_percent")) {  // a value at each of the table's humidities
    for (std::size_t k = 0; k < law["rh_percent"].size(); ++k)
      if (law["rh_percent"][k].get<double>() == rh) return law["values"][k].get<double>();
    ADD_FAILURE() << "no truth at RH " << rh;
    return std::nan("");
  }
  return law["value_at_0"].get<double>() * std::exp(-rh / law["rh_scale_percent"].get<double>());
}

// With `fidelity` (the slow suite) the bed's mechanics are candidates too,
// as by default; without it only the charge mechanisms are, unless the
// table hides a mechanics effect (its grid runs are the coupled DEM's).
inline void CheckConcealedTable(const std::string& name, bool fidelity) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  const auto answers = nlohmann::json::parse(ReadText(source + "/tests/data/concealed/answers.json"));
  const auto& answer = answers["tables"][name];
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string();
  // The bed that diagnoses the table: the calibration bed, or the table's own ("config").
  const std::string config = answer.value("config", std::string("data/configs/calibration_bed.toml"));
  std::vector<std::string> args = {source + "/data/concealed/" + name + ".csv", "-c",
                                   source + "/" + config, "-o", out, "--cache",
                                   TRIBOCAL_TEST_CACHE_DIR "/diagnose_records", "--threads", "2", "-q", "--no-plot"};
  if (!fidelity) args.push_back("--no-fidelity");
  if (!fidelity && answer.value("kind", std::string("charging")) != "mechanics") {
    args.push_back("--bed-mechanics");
    args.push_back("none");
  }
  if (answer.contains("realizations")) {
    args.push_back("--realizations");
    args.push_back(std::to_string(answer["realizations"].get<int>()));
  }
  const RunResult r = RunTribocalCommand(tmp, "diagnose", args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto d = nlohmann::json::parse(ReadText(out + "/diagnosis.json"));
  const std::string text = ReadText(out + "/diagnosis.txt");
  std::set<std::string> expect;
  for (const auto& k : answer["expect"]) expect.insert(k.get<std::string>());
  if (expect.empty()) {
    EXPECT_EQ(d["verdict"].get<std::string>(), "no missing physics detected") << text;
    EXPECT_TRUE(d["chosen"].is_null()) << text;
    return;
  }
  ASSERT_EQ(d["verdict"].get<std::string>(), "explained") << text;
  const auto& candidates = d["candidates"];
  auto chosen = std::find_if(candidates.begin(), candidates.end(),
                             [&](const auto& c) { return c["name"] == d["chosen"]; });
  ASSERT_NE(chosen, candidates.end());
  // With the fidelity check the answer is the fit corrected by the coupled DEM.
  if (fidelity) {
    ASSERT_TRUE(d.contains("corrected")) << text;
    chosen = d.find("corrected");
  }
  std::set<std::string> found;
  for (const auto& k : (*chosen)["mechanisms"]) found.insert(k.get<std::string>());
  EXPECT_EQ(found, expect) << text;
  if (found != expect) return;
  const double after = (*chosen)["reduced_chi2"].get<double>();
  EXPECT_GE(after, 0.5) << text;
  EXPECT_LE(after, 1.6) << text;
  EXPECT_LT((*chosen)["held_out_rms_sigma"].get<double>(), d["baseline"]["held_out_rms_sigma"].get<double>()) << text;
  // The parameters against the truth: only for the answer corrected by the
  // coupled DEM. Without the fidelity check they are the reduced model's,
  // whose field approximation the check exists to correct (parameter
  // recovery where the forward model is exact: diagnosis_test.cc).
  int resolved = 0;
  for (const auto& p : (*chosen)["parameters"]) {
    if (!fidelity) {
      if (!p["at_bound"].get<bool>() && !p["no_effect"].get<bool>() && !p["standard_error"].is_null()) ++resolved;
      continue;
    }
    const std::string key = p["mechanism"].get<std::string>() + "." + p["name"].get<std::string>();
    ASSERT_TRUE(answer["parameters"].contains(key)) << key;
    if (p["at_bound"].get<bool>() || p["no_effect"].get<bool>() || p["standard_error"].is_null())
      continue;  // not resolved by these readings
    ++resolved;
    const double rh = p["rh_percent"].is_null() ? 0.0 : p["rh_percent"].get<double>();
    const double truth = TruthAt(answer["parameters"][key], rh), value = p["value"].get<double>();
    // The chosen model's parameters carry their two-standard-error range
    // from the chi^2 profile (asymmetric where chi^2 is not a parabola).
    const auto& range = p["range_2se"];
    if (!range[0].is_null() && !range[1].is_null()) {
      EXPECT_GE(truth, range[0].get<double>()) << key << " at RH " << rh << ": fitted " << value << "\n" << text;
      EXPECT_LE(truth, range[1].get<double>()) << key << " at RH " << rh << ": fitted " << value << "\n" << text;
    } else if (!p["log10_standard_error"].is_null()) {
      EXPECT_LE(std::abs(std::log10(value) - std::log10(truth)), 2.0 * p["log10_standard_error"].get<double>())
          << key << " at RH " << rh << ": fitted " << value << ", truth " << truth << "\n" << text;
    } else {
      EXPECT_LE(std::abs(value - truth), 2.0 * p["standard_error"].get<double>())
          << key << " at RH " << rh << ": fitted " << value << ", truth " << truth << "\n" << text;
    }
  }
  EXPECT_GT(resolved, 0) << text;
  // The final answer's check: the coupled DEM at the corrected parameters.
  if (fidelity) {
    EXPECT_FALSE(d["fidelity_after_correction"]["flagged"].get<bool>()) << text;
  }
}

}  // namespace tribo::app::testing
