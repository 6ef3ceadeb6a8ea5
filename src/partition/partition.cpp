#include "posa/partition/partition.hpp"

#include <algorithm>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "posa/core/error.hpp"

namespace posa {

Partition::Partition(int num_dims, std::vector<std::vector<int>> blocks) : num_dims_(num_dims) {
  POSA_REQUIRE(num_dims > 0,
               "a partition needs at least one dimension, got " + std::to_string(num_dims));
  block_of_.assign(static_cast<size_t>(num_dims), -1);
  for (size_t k = 0; k < blocks.size(); ++k) {
    POSA_REQUIRE(!blocks[k].empty(), "partition block " + std::to_string(k) + " is empty");
    for (int d : blocks[k]) {
      POSA_REQUIRE(d >= 0 && d < num_dims, "partition dim " + std::to_string(d) +
                                               " is outside 0.." + std::to_string(num_dims - 1));
      POSA_REQUIRE(block_of_[static_cast<size_t>(d)] < 0,
                   "partition dim " + std::to_string(d) + " appears more than once");
      block_of_[static_cast<size_t>(d)] = static_cast<int>(k);
    }
  }
  for (int d = 0; d < num_dims; ++d) {
    POSA_REQUIRE(block_of_[static_cast<size_t>(d)] >= 0,
                 "partition does not cover dim " + std::to_string(d));
  }
  for (auto& b : blocks) std::sort(b.begin(), b.end());
  std::sort(blocks.begin(), blocks.end(), [](const auto& a, const auto& b) { return a[0] < b[0]; });
  blocks_ = std::move(blocks);
  for (size_t k = 0; k < blocks_.size(); ++k)
    for (int d : blocks_[k]) block_of_[static_cast<size_t>(d)] = static_cast<int>(k);
}

Partition Partition::single_block(int num_dims) {
  std::vector<int> all(static_cast<size_t>(std::max(num_dims, 0)));
  for (int i = 0; i < num_dims; ++i) all[static_cast<size_t>(i)] = i;
  return Partition(num_dims, {all});
}

Partition Partition::singletons(int num_dims) {
  std::vector<std::vector<int>> blocks;
  for (int i = 0; i < num_dims; ++i) blocks.push_back({i});
  return Partition(num_dims, std::move(blocks));
}

Partition Partition::from_labels(const std::vector<int>& labels) {
  std::map<int, std::vector<int>> groups;
  for (size_t i = 0; i < labels.size(); ++i) groups[labels[i]].push_back(static_cast<int>(i));
  std::vector<std::vector<int>> blocks;
  for (auto& [label, dims] : groups) blocks.push_back(std::move(dims));
  return Partition(static_cast<int>(labels.size()), std::move(blocks));
}

namespace {

// Splits at every `sep`, keeping empty pieces (also a trailing one), so that
// "0,1|" or "0,1," are reported instead of silently accepted.
std::vector<std::string> split(const std::string& text, char sep) {
  std::vector<std::string> pieces;
  size_t start = 0;
  while (true) {
    const size_t end = text.find(sep, start);
    if (end == std::string::npos) {
      pieces.push_back(text.substr(start));
      return pieces;
    }
    pieces.push_back(text.substr(start, end - start));
    start = end + 1;
  }
}

}  // namespace

Partition Partition::parse(int num_dims, const std::string& text) {
  POSA_REQUIRE(!text.empty(), "partition text is empty (expected e.g. 0,2|1,3)");
  std::vector<std::vector<int>> blocks;
  for (const std::string& block_text : split(text, '|')) {
    std::vector<int> block;
    // An empty block text becomes an empty block, which the constructor
    // reports by index.
    if (!block_text.empty()) {
      for (const std::string& dim_text : split(block_text, ',')) {
        size_t used = 0;
        int d = -1;
        try {
          d = std::stoi(dim_text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        POSA_REQUIRE(used > 0 && used == dim_text.size(),
                     "partition '" + text + "': '" + dim_text + "' is not a dimension index");
        block.push_back(d);
      }
    }
    blocks.push_back(std::move(block));
  }
  return Partition(num_dims, std::move(blocks));
}

std::string Partition::to_string() const {
  std::string out;
  for (size_t k = 0; k < blocks_.size(); ++k) {
    if (k > 0) out += '|';
    for (size_t i = 0; i < blocks_[k].size(); ++i) {
      if (i > 0) out += ',';
      out += std::to_string(blocks_[k][i]);
    }
  }
  return out;
}

}  // namespace posa
