// Tests for posa::Partition: validation, canonical form, factories,
// text round trip and block look-ups.

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/partition/partition.hpp"

namespace {

using posa::Partition;
using Blocks = std::vector<std::vector<int>>;

// Runs `fn`, expects a posa::Error and returns its message ("" and a test
// failure if nothing or something else was thrown).
using posa::testing::error_message;
using posa::testing::expect_error;

// Checks block(), blocks(), block_of() and same_block() agree with `expected`
// (given in canonical form).
void expect_blocks(const Partition& p, int m, const Blocks& expected) {
  ASSERT_EQ(p.num_dims(), m);
  ASSERT_EQ(p.num_blocks(), static_cast<int>(expected.size()));
  EXPECT_EQ(p.blocks(), expected);
  for (int k = 0; k < p.num_blocks(); ++k) {
    EXPECT_EQ(p.block(k), expected[static_cast<size_t>(k)]);
    for (int d : expected[static_cast<size_t>(k)]) EXPECT_EQ(p.block_of(d), k) << "dim " << d;
  }
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      bool same = false;
      for (const auto& b : expected) {
        const bool has_i = std::find(b.begin(), b.end(), i) != b.end();
        const bool has_j = std::find(b.begin(), b.end(), j) != b.end();
        same = same || (has_i && has_j);
      }
      EXPECT_EQ(p.same_block(i, j), same) << i << "," << j;
    }
}

TEST(PartitionTest, CanonicalisesDimsAndBlocks) {
  const Partition p(7, {{6, 4, 2}, {5, 0}, {3, 1}});
  expect_blocks(p, 7, {{0, 5}, {1, 3}, {2, 4, 6}});
  EXPECT_EQ(p.to_string(), "0,5|1,3|2,4,6");
}

TEST(PartitionTest, EqualityIndependentOfInputOrder) {
  const Partition a(6, {{0, 3}, {1, 4, 5}, {2}});
  const Partition b(6, {{2}, {5, 1, 4}, {3, 0}});
  const Partition c(6, {{4, 5, 1}, {0, 3}, {2}});
  EXPECT_TRUE(a == b);
  EXPECT_TRUE(b == c);
  EXPECT_EQ(a.blocks(), b.blocks());
  // Same number of blocks but a different grouping.
  const Partition d(6, {{0, 4}, {1, 3, 5}, {2}});
  EXPECT_FALSE(a == d);
  // Coarser grouping.
  const Partition e(6, {{0, 3, 2}, {1, 4, 5}});
  EXPECT_FALSE(a == e);
  EXPECT_FALSE(Partition::single_block(3) == Partition::singletons(3));
}

TEST(PartitionTest, RejectsMissingDim) {
  expect_error([] { Partition(4, {{0, 1}, {3}}); }, {"does not cover dim 2"});
  expect_error([] { Partition(3, {{1, 2}}); }, {"does not cover dim 0"});
}

TEST(PartitionTest, RejectsDuplicateDim) {
  expect_error([] { Partition(4, {{0, 1}, {2, 1, 3}}); }, {"dim 1", "more than once"});
  expect_error([] { Partition(3, {{0, 0, 1, 2}}); }, {"dim 0", "more than once"});
}

TEST(PartitionTest, RejectsDimOutOfRange) {
  expect_error([] { Partition(3, {{0, 1}, {-1, 2}}); }, {"dim -1", "outside 0..2"});
  expect_error([] { Partition(3, {{0, 1, 2}, {3}}); }, {"dim 3", "outside 0..2"});
  expect_error([] { Partition(3, {{0, 7, 1, 2}}); }, {"dim 7", "outside 0..2"});
}

TEST(PartitionTest, RejectsEmptyBlock) {
  expect_error([] { Partition(3, {{0, 1}, {}, {2}}); }, {"block 1", "empty"});
  expect_error([] { Partition(2, {{}, {0, 1}}); }, {"block 0", "empty"});
}

TEST(PartitionTest, RejectsZeroDims) {
  expect_error([] { Partition(0, {}); }, {"at least one dimension"});
  expect_error([] { Partition(-2, {}); }, {"at least one dimension", "-2"});
  expect_error([] { (void)Partition::single_block(0); }, {"at least one dimension"});
  expect_error([] { (void)Partition::singletons(0); }, {"at least one dimension"});
  expect_error([] { (void)Partition::from_labels({}); }, {"at least one dimension"});
}

TEST(PartitionTest, SingleBlockAndSingletons) {
  expect_blocks(Partition::single_block(5), 5, {{0, 1, 2, 3, 4}});
  expect_blocks(Partition::singletons(4), 4, {{0}, {1}, {2}, {3}});
  expect_blocks(Partition::single_block(1), 1, {{0}});
  EXPECT_TRUE(Partition::single_block(1) == Partition::singletons(1));
  EXPECT_EQ(Partition::single_block(4).to_string(), "0,1,2,3");
  EXPECT_EQ(Partition::singletons(4).to_string(), "0|1|2|3");
}

TEST(PartitionTest, FromLabels) {
  // Arbitrary (negative, large, unordered) labels; grouping is all that counts.
  const Partition p = Partition::from_labels({9, -3, 4, -3, 9, 4, 4});
  expect_blocks(p, 7, {{0, 4}, {1, 3}, {2, 5, 6}});
  EXPECT_TRUE(p == Partition(7, {{1, 3}, {6, 5, 2}, {4, 0}}));
  expect_blocks(Partition::from_labels({1, 1, 1}), 3, {{0, 1, 2}});
  expect_blocks(Partition::from_labels({2, 1, 0}), 3, {{0}, {1}, {2}});
}

TEST(PartitionTest, ParseToStringRoundTripNonContiguous) {
  const Partition p = Partition::parse(8, "0,5,7|1,2|3,4,6");
  expect_blocks(p, 8, {{0, 5, 7}, {1, 2}, {3, 4, 6}});
  EXPECT_EQ(p.to_string(), "0,5,7|1,2|3,4,6");
  EXPECT_TRUE(Partition::parse(8, p.to_string()) == p);

  // Non-canonical text parses to the canonical partition.
  const Partition q = Partition::parse(8, "6,3,4|7,0,5|2,1");
  EXPECT_TRUE(q == p);
  EXPECT_EQ(q.to_string(), "0,5,7|1,2|3,4,6");

  for (const std::string text : {"0", "0|1|2", "0,1,2", "0,2|1,3", "0,6|1,5|2,4|3"}) {
    int m = 0;
    for (char ch : text)
      if (ch >= '0' && ch <= '9') m = std::max(m, ch - '0' + 1);
    const Partition r = Partition::parse(m, text);
    EXPECT_EQ(r.to_string(), text);
    EXPECT_TRUE(Partition::parse(m, r.to_string()) == r);
  }
  // Multi-digit dims.
  const Partition big = Partition::parse(12, "0,11|1,2,3,4,5,6,7,8,9,10");
  EXPECT_EQ(big.block_of(11), 0);
  EXPECT_EQ(big.to_string(), "0,11|1,2,3,4,5,6,7,8,9,10");
}

TEST(PartitionTest, ParseRejectsMalformedText) {
  expect_error([] { (void)Partition::parse(2, "0,a|1"); }, {"'a'", "not a dimension index"});
  expect_error([] { (void)Partition::parse(2, ""); }, {"empty"});
  expect_error([] { (void)Partition::parse(2, "0,,1"); }, {"''", "not a dimension index"});
  expect_error([] { (void)Partition::parse(2, "0,1x"); }, {"'1x'", "not a dimension index"});
  expect_error([] { (void)Partition::parse(2, "|0,1"); }, {"block 0", "empty"});
  expect_error([] { (void)Partition::parse(2, "0||1"); }, {"block 1", "empty"});
  expect_error([] { (void)Partition::parse(2, "0,1|"); }, {"empty"});
  expect_error([] { (void)Partition::parse(2, "0,1,"); }, {"not a dimension index"});
  expect_error([] { (void)Partition::parse(2, "99999999999999999999|0,1"); },
               {"not a dimension index"});
  // Well-formed text that is not a valid partition of m dims.
  expect_error([] { (void)Partition::parse(3, "0|1"); }, {"does not cover dim 2"});
  expect_error([] { (void)Partition::parse(2, "0|1|2"); }, {"dim 2", "outside 0..1"});
  expect_error([] { (void)Partition::parse(2, "0,1|1"); }, {"dim 1", "more than once"});
}

TEST(PartitionTest, BlockOfAndSameBlock) {
  const Partition p = Partition::parse(7, "0,5,6|1,3|2,4");
  EXPECT_EQ(p.block_of(0), 0);
  EXPECT_EQ(p.block_of(5), 0);
  EXPECT_EQ(p.block_of(6), 0);
  EXPECT_EQ(p.block_of(1), 1);
  EXPECT_EQ(p.block_of(3), 1);
  EXPECT_EQ(p.block_of(2), 2);
  EXPECT_EQ(p.block_of(4), 2);
  EXPECT_TRUE(p.same_block(0, 6));
  EXPECT_TRUE(p.same_block(6, 5));
  EXPECT_TRUE(p.same_block(3, 1));
  EXPECT_TRUE(p.same_block(4, 4));
  EXPECT_FALSE(p.same_block(0, 1));
  EXPECT_FALSE(p.same_block(4, 5));
  EXPECT_FALSE(p.same_block(2, 3));
  expect_blocks(p, 7, {{0, 5, 6}, {1, 3}, {2, 4}});
}

}  // namespace
