#include "core/progress.h"

#include <gtest/gtest.h>

#include <thread>

namespace photorig::core {
namespace {

TEST(Progress, PlainLinesAtSteps) {
  std::vector<std::string> lines;
  ProgressOptions o;
  o.sink = [&](const std::string& s) { lines.push_back(s); };
  o.plain_step_percent = 25;
  {
    Progress p("work", 8, o);
    for (int i = 0; i < 8; ++i) p.Advance();
  }
  // 0%..100% in 25% steps: 12.5 (0), 25, 37.5(25), 50, ..., 100 → lines at 0, 25, 50, 75, 100 + done.
  ASSERT_GE(lines.size(), 5u);
  EXPECT_NE(lines.front().find("work: 12%"), std::string::npos);
  EXPECT_NE(lines[lines.size() - 2].find("100% (8/8)"), std::string::npos);
  EXPECT_NE(lines.back().find("done (8/8)"), std::string::npos);
}

TEST(Progress, ThreadSafeCount) {
  ProgressOptions o;
  o.quiet = true;
  Progress p("x", 4000, o);
  std::vector<std::thread> t;
  for (int i = 0; i < 4; ++i)
    t.emplace_back([&] {
      for (int k = 0; k < 1000; ++k) p.Advance();
    });
  for (auto& th : t) th.join();
  EXPECT_EQ(p.done(), 4000);
}

}  // namespace
}  // namespace photorig::core
