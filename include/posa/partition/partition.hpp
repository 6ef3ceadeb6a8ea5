#pragma once
// A partition of the action dimensions {0..m-1} into K non-empty blocks.
// Blocks need not be contiguous (the learner may group dims 0, 5 and 7).
// Canonical form: dims inside a block ascending, blocks ordered by their
// smallest dim, so two partitions are equal exactly when they group the
// dims the same way.

#include <string>
#include <vector>

namespace posa {

class Partition {
 public:
  // Validates: every dim in 0..m-1 exactly once, no empty block; otherwise
  // an Error that names the offending dim or block.
  Partition(int num_dims, std::vector<std::vector<int>> blocks);

  static Partition single_block(int num_dims);  // K = 1
  static Partition singletons(int num_dims);    // K = m
  // From a label per dim (labels are arbitrary integers).
  static Partition from_labels(const std::vector<int>& labels);
  // Parses "0,5,7|1,2|3,4,6"; the inverse of to_string().
  static Partition parse(int num_dims, const std::string& text);

  [[nodiscard]] int num_dims() const { return num_dims_; }
  [[nodiscard]] int num_blocks() const { return static_cast<int>(blocks_.size()); }
  [[nodiscard]] const std::vector<int>& block(int k) const {
    return blocks_[static_cast<size_t>(k)];
  }
  [[nodiscard]] const std::vector<std::vector<int>>& blocks() const { return blocks_; }
  // Block index of dim i.
  [[nodiscard]] int block_of(int dim) const { return block_of_[static_cast<size_t>(dim)]; }
  [[nodiscard]] bool same_block(int i, int j) const { return block_of(i) == block_of(j); }

  [[nodiscard]] std::string to_string() const;
  bool operator==(const Partition& other) const { return blocks_ == other.blocks_; }

 private:
  int num_dims_;
  std::vector<std::vector<int>> blocks_;
  std::vector<int> block_of_;
};

}  // namespace posa
