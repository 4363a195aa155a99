// The cache keys of the forward runs (forward_runs.hpp): one layout for every
// kind of run, so that a key names what made the run and nothing else.
#include "tribo/calibration/forward_runs.hpp"

#include <gtest/gtest.h>

namespace tribo::calibration {
namespace {

TEST(ForwardRuns, AKeyNamesTheKindTheBuildTheThreadsTheDetailsAndTheConfig) {
  EXPECT_EQ(RunKey("tribocal charging response 1", "0.1.0 abc GNU-12 Release", 2, "mass_loading_g 0.5",
                   "[run]\nthreads = 2\n"),
            "tribocal charging response 1\nbuild 0.1.0 abc GNU-12 Release\nthreads 2\nmass_loading_g 0.5\n"
            "config:\n[run]\nthreads = 2\n");
  EXPECT_EQ(RunKey("tribocal synthesize run 1", "b", 1, "", "x"), "tribocal synthesize run 1\nbuild b\nthreads 1\nconfig:\nx");
}

}  // namespace
}  // namespace tribo::calibration
