// GoogleTest main for photorig: a binary whose tests all skipped (absent data or hardware)
// exits 77, so CTest reports it as skipped rather than passed (SKIP_RETURN_CODE 77).
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  if (rc != 0) return rc;
  const auto* unit = ::testing::UnitTest::GetInstance();
  if (unit->test_to_run_count() > 0 && unit->skipped_test_count() == unit->test_to_run_count()) {
    std::fprintf(stderr, "photorig: every test in this binary skipped (see messages above)\n");
    return 77;
  }
  return 0;
}
