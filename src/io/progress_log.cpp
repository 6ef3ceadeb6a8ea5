#include "posa/io/progress_log.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>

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

// The fields of one row (the writer never puts a line break in a field);
// -1 when a quote is left open.
long field_count(std::string_view line) {
  long fields = 1;
  bool quoted = false;
  for (char c : line) {
    if (c == '"') quoted = !quoted;
    if (c == ',' && !quoted) ++fields;
  }
  return quoted ? -1 : fields;
}

// What is wrong with a row of the log, or "" when it is complete; its
// iteration (the first field) into `iteration`.
std::string row_problem(std::string_view line, bool terminated, std::size_t columns,
                        long& iteration) {
  const std::string_view first = line.substr(0, line.find(','));
  const auto [end, ec] = std::from_chars(first.data(), first.data() + first.size(), iteration);
  if (ec != std::errc() || end != first.data() + first.size() || iteration < 1)
    return "does not start with an iteration number";
  const long fields = field_count(line);
  if (!terminated || fields < static_cast<long>(columns))
    return "is cut short (" + std::to_string(std::max(fields, 0L)) + " of " +
           std::to_string(columns) + " fields" + (terminated ? "" : ", no line end") + ")";
  if (fields > static_cast<long>(columns))
    return "has " + std::to_string(fields) + " fields, not " + std::to_string(columns);
  return "";
}

}  // namespace

// The rows are read in order; `previous` is the iteration of the last one
// kept, and every row before `last_due` (the last one that must be there)
// must be complete and where it belongs. A bad row after that is where a
// crash cut the log after the checkpoint: dropped, as the rows after it.
std::string resumable_rows(const std::filesystem::path& path,
                           const std::vector<std::string>& columns, long after, long every) {
  const std::string header = join(columns);
  const std::string why = "; the checkpoint is at iteration " + std::to_string(after) +
                          ", and a past iteration's row cannot be rebuilt from it: start the run "
                          "again (--overwrite) or keep it as it is";
  const long last_due = every == 0 ? after : std::max(0L, (after - 1) / every * every);
  if (!std::filesystem::exists(path)) {
    POSA_REQUIRE(last_due == 0, path.string() + " is missing" + why);
    return header + "\n";
  }
  const std::vector<std::uint8_t> bytes = read_file(path);
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  std::size_t pos = text.find('\n');
  POSA_REQUIRE(text.substr(0, pos) == header,
               path.string() + " has different columns than this posa writes");
  std::string kept = header + "\n";
  long previous = 0, line_number = 1;
  while (pos != std::string_view::npos && pos + 1 < text.size()) {
    const std::size_t start = pos + 1;
    pos = text.find('\n', start);
    const std::size_t length = pos == std::string_view::npos ? pos : pos - start;
    const std::string_view line = text.substr(start, length);
    ++line_number;
    long iteration = 0;
    std::string problem =
        row_problem(line, pos != std::string_view::npos, columns.size(), iteration);
    if (problem.empty() && iteration > after) break;
    // The next row due: the next iteration, or the next multiple of every.
    const long due = every == 0 ? previous + 1 : (previous / every + 1) * every;
    const bool skips = every == 0 ? iteration != due : iteration > due && due <= last_due;
    if (problem.empty() && (iteration <= previous || skips))
      problem = "is iteration " + std::to_string(iteration) + " where iteration " +
                std::to_string(due) + " belongs";
    if (!problem.empty() && previous >= last_due) break;
    POSA_REQUIRE(problem.empty(),
                 path.string() + ": line " + std::to_string(line_number) + " " + problem + why);
    kept.append(line).push_back('\n');
    previous = iteration;
  }
  POSA_REQUIRE(previous >= last_due, path.string() + " ends at iteration " +
                                         std::to_string(previous) + ", before iteration " +
                                         std::to_string(last_due) + why);
  return kept;
}

ProgressLog::ProgressLog(const std::filesystem::path& path, std::vector<std::string> columns,
                         long resume_after, long every)
    : path_(path), columns_(std::move(columns)) {
  const std::string kept = resume_after >= 0 ? resumable_rows(path, columns_, resume_after, every)
                                             : join(columns_) + "\n";
  write_file_atomic(path, {kept.begin(), kept.end()});
  file_ = std::fopen(path.c_str(), "a");
  POSA_REQUIRE(file_ != nullptr, "cannot append to " + path.string() + ": " + std::strerror(errno));
}

ProgressLog::~ProgressLog() {
  if (file_ != nullptr) std::fclose(file_);
}

void ProgressLog::write_row(const std::vector<std::string>& values) {
  POSA_REQUIRE(values.size() == columns_.size(), "progress row has the wrong number of values");
  const std::string line = join(values) + "\n";
  if (injected_write_failure()) {  // half the row, as a full disk leaves it
    std::fwrite(line.data(), 1, line.size() / 2, file_);
    std::fflush(file_);
    throw Error("cannot write " + path_.string() + ": " + std::strerror(ENOSPC));
  }
  POSA_REQUIRE(std::fputs(line.c_str(), file_) >= 0 && std::fflush(file_) == 0,
               "cannot write " + path_.string() + ": " + std::strerror(errno));
}

}  // namespace posa::io
