// Every concealed-effect table of data/concealed/ through `tribocal
// diagnose`, with the fidelity check of the chosen model (label slow:
// about 20 minutes on 2 cores once the bed records exist).
#include "../apps/concealed_diagnosis.hpp"

namespace tribo::app::testing {
namespace {

class ConcealedTable : public ::testing::TestWithParam<const char*> {};

TEST_P(ConcealedTable, IsDiagnosedAsItsAnswerKeySays) { CheckConcealedTable(GetParam(), true); }

INSTANTIATE_TEST_SUITE_P(All, ConcealedTable,
                         ::testing::Values("c01", "c02", "c03", "c04", "c05", "c06", "c07", "c08", "c09", "c10", "c11",
                                           "c12"));

}  // namespace
}  // namespace tribo::app::testing
