#include "posa/io/progress_log.hpp"

#include <fstream>
#include <sstream>

#include "posa/core/error.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::io {
namespace {

// RFC 4180: a field holding a comma, quote or line break is quoted, with
// quotes doubled (a partition such as 0,5|1,2 is one field).
std::string csv_field(const std::string& item) {
  if (item.find_first_of(",\"\n\r") == std::string::npos) return item;
  std::string out;
  out.reserve(item.size() + 2);
  out.push_back('"');
  for (char c : item) {
    if (c == '"') out.push_back('"');
    out.push_back(c);
  }
  out.push_back('"');
  return out;
}

std::string join(const std::vector<std::string>& items) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) {
    if (i > 0) out.push_back(',');
    out += csv_field(items[i]);
  }
  return out;
}

}  // namespace

ProgressLog::ProgressLog(const std::filesystem::path& path, std::vector<std::string> columns,
                         long resume_after)
    : columns_(std::move(columns)) {
  std::string kept = join(columns_) + "\n";
  if (resume_after >= 0 && std::filesystem::exists(path)) {
    std::ifstream in(path);
    std::string line;
    std::getline(in, line);
    POSA_REQUIRE(line == join(columns_),
                 path.string() + " has different columns than this posa writes");
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      const long iteration = std::stol(line.substr(0, line.find(',')));
      if (iteration <= resume_after) kept += line + "\n";
    }
  }
  write_file_atomic(path, {kept.begin(), kept.end()});
  file_ = std::fopen(path.c_str(), "a");
  POSA_REQUIRE(file_ != nullptr, "cannot append to " + path.string());
}

ProgressLog::~ProgressLog() {
  if (file_ != nullptr) std::fclose(file_);
}

void ProgressLog::write_row(const std::vector<std::string>& values) {
  POSA_REQUIRE(values.size() == columns_.size(), "progress row has the wrong number of values");
  const std::string line = join(values) + "\n";
  POSA_REQUIRE(std::fputs(line.c_str(), file_) >= 0 && std::fflush(file_) == 0,
               "cannot write the progress log");
}

}  // namespace posa::io
