// Index ranges "S:T:E": the one parser behind the CLI, Python and the experiment config.

#include "vprfilter/core/index_range.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "test_support.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using testing::ErrorMessageOf;
using ::testing::HasSubstr;

TEST(IndexRangeTest, ParsesMatlabStyleRangesWithEndIncluded) {
  const IndexRange r = ParseIndexRange("1470:5:1715", "--calib");
  EXPECT_EQ(r.start, 1470);
  EXPECT_EQ(r.step, 5);
  EXPECT_EQ(r.end, 1715);
  const auto values = Expand(r);
  ASSERT_EQ(values.size(), 50u);
  EXPECT_EQ(values.front(), 1470);
  EXPECT_EQ(values.back(), 1715);
  EXPECT_THAT(Expand(ParseIndexRange("0:3:7", "--calib")), ElementsAre(0, 3, 6));
  EXPECT_THAT(Expand(ParseIndexRange("4:6", "--calib")), ElementsAre(4, 5, 6));
  EXPECT_THAT(Expand(ParseIndexRange(" 9 ", "--calib")), ElementsAre(9));
}

TEST(IndexRangeTest, RejectsMalformedRangesNamingTheFieldAndTheForm) {
  for (const char* text : {"", "a:b", "1:2:3:4", "-1:5", "1.5:3", "3x", "1::4"}) {
    const std::string message =
        ErrorMessageOf([&] { ParseIndexRange(text, "CalibrateOptions::negative_range"); });
    EXPECT_THAT(message, HasSubstr("CalibrateOptions::negative_range \"" + std::string(text)))
        << text;
    EXPECT_THAT(message, HasSubstr("expected START:STEP:END")) << text;
  }
  EXPECT_THAT(ErrorMessageOf([] { ParseIndexRange("1:0:5", "queries"); }),
              HasSubstr("queries \"1:0:5\": the step must be positive"));
  EXPECT_THAT(ErrorMessageOf([] { ParseIndexRange("5:1", "queries"); }),
              HasSubstr("queries \"5:1\": END is smaller than START"));
}

TEST(SelectQueryIndicesTest, EmptyTextSelectsAllAndARangeItsValues) {
  EXPECT_THAT(SelectQueryIndices("", 4, "queries"), ElementsAre(0, 1, 2, 3));
  EXPECT_TRUE(SelectQueryIndices("", 0, "queries").empty());
  EXPECT_THAT(SelectQueryIndices("1:2:3", 4, "queries"), ElementsAre(1, 3));
}

TEST(SelectQueryIndicesTest, AnIndexPastTheEndNamesTheFieldAndTheCount) {
  EXPECT_EQ(ErrorMessageOf([] { SelectQueryIndices("0:5", 3, "MatchPipelineOptions::queries"); }),
            "MatchPipelineOptions::queries 0:5: index 5 is outside the 3 queries (0..2)");
  EXPECT_THAT(ErrorMessageOf([] { SelectQueryIndices("x", 3, "queries"); }),
              HasSubstr("queries \"x\": expected START:STEP:END"));
}

}  // namespace
}  // namespace vprfilter
