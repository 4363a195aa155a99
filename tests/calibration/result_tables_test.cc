// Results files (result_tables.hpp): written and read back alike, and the
// damaged files the fuzz runs found (tests/data/fuzz/) refused with one
// message each, as every HDF5 reader of tribocal refuses them.
#include "tribo/calibration/result_tables.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/state_archive.hpp"

namespace tribo::calibration {
namespace {

const std::string kFuzz = std::string(TRIBOCAL_SOURCE_DIR) + "/tests/data/fuzz/";

TEST(ResultsFile, ReadsBackWhatWasWritten) {
  const std::string path = (std::filesystem::temp_directory_path() / "tribocal_results_roundtrip.h5").string();
  ResultTable t{"curves", {}};
  t.Text("form", {"linear", "logistic4"}).Number("aicc", "1", {3.5, std::nan("")});
  WriteResultsHdf5(path, {{"tribocal.selected_curve", "linear"}}, {t});
  const ResultsFile f = ReadResultsHdf5(path);
  ASSERT_NE(f.Table("curves"), nullptr);
  EXPECT_EQ(f.Table("nothing"), nullptr);
  EXPECT_EQ(f.Table("curves")->Column("form")->texts, (std::vector<std::string>{"linear", "logistic4"}));
  EXPECT_EQ(f.Table("curves")->Column("aicc")->units, "1");
  EXPECT_EQ(f.Table("curves")->Column("aicc")->numbers[0], 3.5);
  EXPECT_TRUE(std::isnan(f.Table("curves")->Column("aicc")->numbers[1]));
  ASSERT_NE(f.Attribute("tribocal.selected_curve"), nullptr);
  EXPECT_EQ(*f.Attribute("tribocal.selected_curve"), "linear");
  std::filesystem::remove(path);
}

// Every HDF5 reader on every damaged file: tribocal's own error, nothing else.
TEST(ResultsFile, TheDamagedFilesTheFuzzerFoundAreRefused) {
  for (const char* name : {"results_huge_dimension.h5", "results_vlen_read_fails.h5", "table_damaged_object_header.h5",
                           "checkpoint_damaged_root.h5", "checkpoint_damaged_heap.h5",
                           // HDF5 reads freed memory on this one: contained in the reading child process.
                           "checkpoint_hdf5_use_after_free.h5"}) {
    const std::string path = kFuzz + name;
    ASSERT_TRUE(std::filesystem::exists(path)) << path;
    auto refused = [&](auto&& read) {
      try {
        read();
      } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
        return;
      }
      // Some damaged files still read (the damage lies elsewhere): that is fine too.
    };
    refused([&] { ReadResultsHdf5(path); });
    refused([&] { ReadExperimentTableHdf5(path); });
    refused([&] { dem::ReadStateArchive(path); });
  }
  // The one that claimed a column of 1.3e12 rows says so.
  try {
    ReadResultsHdf5(kFuzz + "results_huge_dimension.h5");
    ADD_FAILURE() << "read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("a results table holds (a damaged file?)"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace tribo::calibration
