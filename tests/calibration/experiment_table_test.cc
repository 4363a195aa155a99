// Experiment tables: the columns DESIGN.md sec. 4 names, and one message per
// kind of bad input (sec. 5) naming the file, line, field, range and value.
#include "tribo/calibration/experiment_table.hpp"

#include <H5Cpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

constexpr const char* kHeader = "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n";

std::string ErrorOf(const std::string& text) {
  try {
    ParseExperimentTable(text, "t.csv");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(ExperimentTable, ReadsRequiredAndOptionalColumnsWithCommentsAndOddSpacing) {
  const std::string text =
      "\xEF\xBB\xBF# made by hand\r\n"
      "#  second line of provenance\n"
      "rh_percent, mass_loading_g ,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg,frequency_hz,replicate\r\n"
      "\n"
      "30,5,60,-4.5,0.2,20,0\r\n"
      "30,5,60,-4.7,0.2,20,1\n"
      "# a comment among the rows\n"
      "50, 10, 120, -2.25e0 , 0.1,,\n";
  const ExperimentTable t = ParseExperimentTable(text, "t.csv");
  ASSERT_EQ(t.rows.size(), 3u);
  EXPECT_EQ(t.comments, (std::vector<std::string>{"made by hand", "second line of provenance"}));
  EXPECT_EQ(t.rows[0].line, 5);
  EXPECT_EQ(t.rows[2].line, 8);
  EXPECT_DOUBLE_EQ(t.rows[2].q_per_m_uC_per_kg, -2.25);
  EXPECT_DOUBLE_EQ(t.rows[2].mass_loading_g, 10.0);
  EXPECT_EQ(t.rows[1].replicate, 1);
  EXPECT_DOUBLE_EQ(*t.rows[0].frequency_hz, 20.0);
  EXPECT_FALSE(t.rows[2].frequency_hz.has_value());  // an empty optional field: not given
  EXPECT_FALSE(t.rows[2].replicate.has_value());
  EXPECT_EQ(t.RelativeHumidities(), (std::vector<double>{30.0, 50.0}));
  EXPECT_EQ(t.MassLoadings(), (std::vector<double>{5.0, 10.0}));
  EXPECT_EQ(t.AtHumidity(30.0).size(), 2u);
}

TEST(ExperimentTable, ReadsWhatASpreadsheetWrites) {
  // A byte-order mark, CRLF line ends, ';' separators and decimal commas:
  // the same rows as the plain table.
  const std::string plain = std::string(kHeader) + "30,5,60,-4.5,0.2\n50,10,120,-2.25,0.1\n";
  const std::string excel =
      "\xEF\xBB\xBFrh_percent;mass_loading_g;time_s;q_per_m_uC_per_kg;sigma_uC_per_kg\r\n"
      "30;5;60;-4,5;0,2\r\n50;10;120;-2,25;0,1\r\n";
  const ExperimentTable a = ParseExperimentTable(plain, "t.csv"), b = ParseExperimentTable(excel, "t.csv");
  ASSERT_EQ(b.rows.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(a.rows[i].q_per_m_uC_per_kg, b.rows[i].q_per_m_uC_per_kg);
    EXPECT_EQ(a.rows[i].sigma_uC_per_kg, b.rows[i].sigma_uC_per_kg);
    EXPECT_EQ(a.rows[i].time_s, b.rows[i].time_s);
  }
  EXPECT_EQ(b.dialect, "';'-separated, decimal commas");
  EXPECT_TRUE(a.dialect.empty());
  EXPECT_EQ(ErrorOf("rh_percent;mass_loading_g;time_s;q_per_m_uC_per_kg;sigma_uC_per_kg\n30;5;60;-1.234,5;0,2\n"),
            "t.csv:2: field 'q_per_m_uC_per_kg': '-1.234,5' has a thousands separator; write the number without it "
            "(a ';'-separated table is read with decimal commas)");
  EXPECT_EQ(ErrorOf("rh_percent;mass_loading_g,time_s\n"),
            "t.csv:1: the header mixes ',' and ';'; separate the columns by one of them");
  EXPECT_EQ(ErrorOf(std::string(kHeader) + "30;5;60;-4,5;0,2\n"),
            "t.csv:2: ';' in a table whose header is comma-separated; use one separator throughout");
}

TEST(ExperimentTable, ReplicatesWithoutSigmaArePooledIntoTheirMeanAndStandardError) {
  const std::string text =
      "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,temperature_C\n"
      "30,5,60,-4.0,21\n30,5,60,-4.6,21\n30,5,60,-4.3,21\n"
      "50,5,60,-2.0,21\n50,5,60,-2.2,21\n";
  const ExperimentTable t = ParseExperimentTable(text, "t.csv");
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_NEAR(t.rows[0].q_per_m_uC_per_kg, -4.3, 1e-12);
  EXPECT_NEAR(t.rows[0].sigma_uC_per_kg, std::sqrt((0.09 + 0.09 + 0.0) / 2.0 / 3.0), 1e-12);
  EXPECT_EQ(t.rows[0].readings, 3);
  EXPECT_EQ(t.rows[0].line, 2);
  EXPECT_NEAR(t.rows[1].q_per_m_uC_per_kg, -2.1, 1e-12);
  EXPECT_NEAR(t.rows[1].sigma_uC_per_kg, 0.1, 1e-12);  // sqrt(0.02 / 1 / 2)
  EXPECT_EQ(t.sigma_source,
            "the standard error of the mean of the replicates (5 readings pooled into 2 conditions, 2-3 each)");
  EXPECT_EQ(t.unused_columns, (std::vector<std::string>{"temperature_C"}));
  // A replicate column numbers them; pooling ignores it.
  const ExperimentTable numbered = ParseExperimentTable(
      "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,replicate\n30,5,60,-4,0\n30,5,60,-5,1\n", "t.csv");
  ASSERT_EQ(numbered.rows.size(), 1u);
  EXPECT_NEAR(numbered.rows[0].sigma_uC_per_kg, 0.5, 1e-12);
}

TEST(ExperimentTable, ASingleReadingWithoutSigmaNamesTheTwoWaysOut) {
  EXPECT_EQ(ErrorOf("rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg\n30,5,60,-4\n30,5,60,-4.4\n50,5,60,-2\n"),
            "t.csv:4: the table has no sigma_uC_per_kg column and the reading at rh_percent 50, mass_loading_g 5, "
            "time_s 60 has no replicate; add a sigma_uC_per_kg column, or give --sigma-rel R (the instrument's "
            "relative uncertainty) with --sigma-floor F (uC/kg)");
  EXPECT_NE(ErrorOf("rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg\n30,5,60,-4\n30,5,60,-4\n")
                .find("t.csv:2: the 2 replicates at rh_percent 30, mass_loading_g 5, time_s 60 agree exactly"),
            std::string::npos);
}

TEST(ExperimentTable, ARelativeUncertaintyGivesEveryReadingItsSigma) {
  SigmaOptions o;
  o.relative = 0.05;
  o.floor_uC_per_kg = 0.1;
  const ExperimentTable t = ParseExperimentTable(
      "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg\n30,5,60,-4\n30,5,60,-4.4\n50,5,60,-1\n", "t.csv", o);
  ASSERT_EQ(t.rows.size(), 3u);  // not pooled
  EXPECT_NEAR(t.rows[0].sigma_uC_per_kg, 0.2, 1e-15);
  EXPECT_NEAR(t.rows[1].sigma_uC_per_kg, 0.22, 1e-15);
  EXPECT_NEAR(t.rows[2].sigma_uC_per_kg, 0.1, 1e-15);  // the floor
  EXPECT_NE(t.sigma_source.find("--sigma-rel"), std::string::npos);
  auto error = [](const std::string& text, const SigmaOptions& options) {
    try {
      ParseExperimentTable(text, "t.csv", options);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_EQ(error(std::string(kHeader) + "30,5,60,-4,0.2\n", o),
            "t.csv: the table has a sigma_uC_per_kg column; --sigma-rel is for tables without one");
  SigmaOptions floor_only;
  floor_only.floor_uC_per_kg = 0.1;
  EXPECT_EQ(error(std::string(kHeader) + "30,5,60,-4,0.2\n", floor_only), "t.csv: --sigma-floor is used with --sigma-rel only");
  SigmaOptions no_floor;
  no_floor.relative = 0.05;
  EXPECT_EQ(error("rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg\n30,5,0,0\n", no_floor),
            "t.csv:2: q/m is 0 and --sigma-floor is 0, so sigma would be 0; give --sigma-floor");
}

TEST(ExperimentTable, HeaderErrorsNameTheColumn) {
  EXPECT_EQ(ErrorOf("rh_percent,mass_loading_g,time_s,sigma_uC_per_kg\n30,5,60,0.1\n"),
            "t.csv:1: missing column 'q_per_m_uC_per_kg'; required: rh_percent, mass_loading_g, time_s, "
            "q_per_m_uC_per_kg, sigma_uC_per_kg");
  EXPECT_EQ(ErrorOf("rh,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n"),
            "t.csv:1: column 'rh' has no unit in its name: write rh_percent");
  EXPECT_EQ(ErrorOf("rh_percent,mass_loading_g,time_min,q_per_m_uC_per_kg,sigma_uC_per_kg\n"),
            "t.csv:1: column 'time_min': this quantity is read in the unit of time_s only (convert the values "
            "and name the column time_s)");
  EXPECT_NE(ErrorOf("rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg,colour\n")
                .find("t.csv:1: unknown column 'colour'; allowed: rh_percent"),
            std::string::npos);
  EXPECT_EQ(ErrorOf("rh_percent,rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n"),
            "t.csv:1: column 'rh_percent' appears twice");
  EXPECT_EQ(ErrorOf("# only a comment\n"), "t.csv: no header line (the first line that is not a '#' comment)");
  EXPECT_EQ(ErrorOf(kHeader), "t.csv: the table has a header but no rows");
}

TEST(ExperimentTable, ValueErrorsNameLineFieldRangeAndValue) {
  const std::string h = kHeader;
  EXPECT_EQ(ErrorOf(h + "30,5,60,-4,0.2\n120,5,60,-4,0.2\n"),
            "t.csv:3: field 'rh_percent': must be in [0, 100] %, got '120'");
  EXPECT_EQ(ErrorOf(h + "30,0,60,-4,0.2\n"), "t.csv:2: field 'mass_loading_g': must be in (0, inf) g, got '0'");
  EXPECT_EQ(ErrorOf(h + "30,-2,60,-4,0.2\n"), "t.csv:2: field 'mass_loading_g': must be in (0, inf) g, got '-2'");
  EXPECT_EQ(ErrorOf(h + "30,5,-1,-4,0.2\n"), "t.csv:2: field 'time_s': must be in [0, inf) s, got '-1'");
  EXPECT_EQ(ErrorOf(h + "30,5,60,nan,0.2\n"), "t.csv:2: field 'q_per_m_uC_per_kg': must be a finite number, got 'nan'");
  EXPECT_EQ(ErrorOf(h + "30,5,60,inf,0.2\n"), "t.csv:2: field 'q_per_m_uC_per_kg': must be a finite number, got 'inf'");
  EXPECT_EQ(ErrorOf(h + "30,5,60,-4x,0.2\n"), "t.csv:2: field 'q_per_m_uC_per_kg': not a number, got '-4x'");
  EXPECT_EQ(ErrorOf(h + "30,5,60,+-4,0.2\n"), "t.csv:2: field 'q_per_m_uC_per_kg': not a number, got '+-4'");
  EXPECT_EQ(ParseExperimentTable(h + "30,5,60,+4,0.2\n", "t.csv").rows[0].q_per_m_uC_per_kg, 4.0);
  EXPECT_EQ(ErrorOf(h + "30,5,60,,0.2\n"), "t.csv:2: field 'q_per_m_uC_per_kg': a number is required, got ''");
  EXPECT_EQ(ErrorOf(h + "30,5,60,-4,0\n"), "t.csv:2: field 'sigma_uC_per_kg': must be in (0, inf) uC/kg, got '0'");
  EXPECT_EQ(ErrorOf(h + "30,5,60,-4\n"), "t.csv:2: 4 fields, the header has 5");
  EXPECT_EQ(ErrorOf("rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg,collected_fraction\n"
                    "30,5,60,-4,0.2,1.5\n"),
            "t.csv:2: field 'collected_fraction': must be in (0, 1], got '1.5'");
  EXPECT_EQ(ErrorOf("rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg,replicate\n"
                    "30,5,60,-4,0.2,1.5\n"),
            "t.csv:2: field 'replicate': must be an integer >= 0, got '1.5'");
}

TEST(ExperimentTable, DuplicatedConditionNamesBothLines) {
  const std::string h = kHeader;
  EXPECT_EQ(ErrorOf(h + "30,5,60,-4,0.2\n50,5,60,-3,0.2\n30,5,60,-4.1,0.2\n"),
            "t.csv:4: duplicated condition (rh_percent 30, mass_loading_g 5, time_s 60, and the same optional "
            "columns), first on line 2; number repeated readings in a 'replicate' column");
}

TEST(ExperimentTable, MissingFileIsOneMessage) {
  const std::string path = (std::filesystem::temp_directory_path() / "tribocal_no_such_table.csv").string();
  std::filesystem::remove(path);
  try {
    ReadExperimentTable(path);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), path + ": cannot open the experiment table");
  }
}

// An HDF5 table with the given 1-D datasets (doubles, or int64 for "replicate").
std::string WriteHdf5Table(const std::string& name, const std::vector<std::pair<std::string, std::vector<double>>>& columns,
                           const std::string& comments = "") {
  const std::string path = (std::filesystem::temp_directory_path() / name).string();
  H5::H5File file(path, H5F_ACC_TRUNC);
  for (const auto& [column, values] : columns) {
    const hsize_t dims[1] = {values.size()};
    if (column == "replicate") {
      std::vector<std::int64_t> ints(values.begin(), values.end());
      H5::DataSet d = file.createDataSet(column, H5::PredType::NATIVE_INT64, H5::DataSpace(1, dims));
      d.write(ints.data(), H5::PredType::NATIVE_INT64);
    } else {
      H5::DataSet d = file.createDataSet(column, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(1, dims));
      d.write(values.data(), H5::PredType::NATIVE_DOUBLE);
    }
  }
  if (!comments.empty()) {
    H5::StrType type(H5::PredType::C_S1, comments.size());
    file.createAttribute("comments", type, H5::DataSpace(H5S_SCALAR)).write(type, comments);
  }
  return path;
}

std::string Hdf5ErrorOf(const std::string& path) {
  try {
    ReadExperimentTable(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

const std::vector<std::pair<std::string, std::vector<double>>> kHdf5Columns = {
    {"rh_percent", {30, 30, 50}}, {"mass_loading_g", {5, 5, 10}}, {"time_s", {60, 60, 120}},
    {"q_per_m_uC_per_kg", {-4.5, -4.7, -2.25}}, {"sigma_uC_per_kg", {0.2, 0.2, 0.1}}, {"replicate", {0, 1, 0}}};

TEST(ExperimentTableHdf5, ReadsTheSameColumnsAsDatasets) {
  const std::string path = WriteHdf5Table("tribocal_table_ok.H5", kHdf5Columns, "made by a test\nsecond line");
  const ExperimentTable t = ReadExperimentTable(path);
  ASSERT_EQ(t.rows.size(), 3u);
  EXPECT_EQ(t.comments, (std::vector<std::string>{"made by a test", "second line"}));
  EXPECT_EQ(t.rows[1].replicate, 1);
  EXPECT_DOUBLE_EQ(t.rows[2].q_per_m_uC_per_kg, -2.25);
  EXPECT_EQ(t.rows[2].line, 3);  // the row number
  EXPECT_EQ(t.RelativeHumidities(), (std::vector<double>{30.0, 50.0}));
  std::filesystem::remove(path);
}

TEST(ExperimentTableHdf5, ErrorsNameTheDatasetOrTheRow) {
  auto with = [](std::string column, std::vector<double> values) {
    auto c = kHdf5Columns;
    for (auto& [name, v] : c)
      if (name == column) v = values;
    return c;
  };
  std::string p = WriteHdf5Table("tribocal_table_bad.h5", with("rh_percent", {30, 120, 50}));
  EXPECT_EQ(Hdf5ErrorOf(p), p + ": row 2: field 'rh_percent': must be in [0, 100] %, got '120'");
  p = WriteHdf5Table("tribocal_table_bad.h5", with("time_s", {60, 60}));
  EXPECT_EQ(Hdf5ErrorOf(p), p + ": dataset /time_s has 2 rows, /mass_loading_g has 3");
  auto missing = kHdf5Columns;
  missing.erase(missing.begin() + 3);
  p = WriteHdf5Table("tribocal_table_bad.h5", missing);
  EXPECT_EQ(Hdf5ErrorOf(p), p + ": missing dataset /q_per_m_uC_per_kg; required: rh_percent, mass_loading_g, time_s, "
                                "q_per_m_uC_per_kg, sigma_uC_per_kg");
  auto no_sigma = kHdf5Columns;  // rows 1 and 2 are replicates, row 3 is alone
  no_sigma.erase(no_sigma.begin() + 4);
  p = WriteHdf5Table("tribocal_table_bad.h5", no_sigma);
  EXPECT_EQ(Hdf5ErrorOf(p), p + ": row 3: the table has no sigma_uC_per_kg column and the reading at rh_percent 50, "
                                "mass_loading_g 10, time_s 120 has no replicate; add a sigma_uC_per_kg column, or "
                                "give --sigma-rel R (the instrument's relative uncertainty) with --sigma-floor F "
                                "(uC/kg)");
  auto unknown = kHdf5Columns;
  unknown.push_back({"rh", {1, 2, 3}});
  p = WriteHdf5Table("tribocal_table_bad.h5", unknown);
  EXPECT_EQ(Hdf5ErrorOf(p), p + ": dataset /rh: column 'rh' has no unit in its name: write rh_percent");
  auto duplicated = with("replicate", {0, 0, 0});
  p = WriteHdf5Table("tribocal_table_bad.h5", duplicated);
  EXPECT_NE(Hdf5ErrorOf(p).find(p + ": row 2: duplicated condition"), std::string::npos) << Hdf5ErrorOf(p);
  EXPECT_NE(Hdf5ErrorOf(p).find("first on row 1"), std::string::npos) << Hdf5ErrorOf(p);
  std::filesystem::remove(p);
  const std::string not_hdf5 = (std::filesystem::temp_directory_path() / "tribocal_not_hdf5.h5").string();
  std::ofstream(not_hdf5) << "rh_percent\n";
  EXPECT_EQ(Hdf5ErrorOf(not_hdf5), not_hdf5 + ": cannot open the experiment table as HDF5");
  std::filesystem::remove(not_hdf5);
}

}  // namespace
}  // namespace tribo::calibration
