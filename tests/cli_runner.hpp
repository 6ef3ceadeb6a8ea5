#pragma once
// Runs the built posa binary (POSA_CLI_PATH) in a shell and captures its
// output and exit code, for the command-line tests.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace posa::testing {

struct CliResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr, interleaved
};

// `args` are appended to the binary's path as shell words. `prefix` goes
// before the binary (e.g. "timeout -s INT 2").
// An empty scratch directory for one test, unique to this process.
inline std::filesystem::path fresh_dir(const std::string& name) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() /
                                  ("posa-cli-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  return d;
}

// Runs a shell command line, capturing stdout and stderr.
inline CliResult run_shell(const std::string& command) {
  CliResult run;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) {
    ADD_FAILURE() << "cannot run " << command;
    return run;
  }
  char buffer[4096];
  std::size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0) run.output.append(buffer, n);
  const int status = ::pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

inline CliResult run_cli(const std::string& args, const std::string& prefix = "") {
  return run_shell(prefix + " '" + std::string(POSA_CLI_PATH) + "' " + args);
}

inline std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

// Runs the binary with args in the background, waits until every file in
// `watch` has at least `min_lines` lines (at most 60 s), then sends it
// SIGINT and waits for it: an interruption at a known point of the run
// however slow the machine is. The exit code is the binary's.
inline CliResult run_cli_interrupted(const std::string& args, const std::vector<std::string>& watch,
                                     int min_lines) {
  std::string wait_for;
  for (const auto& f : watch)
    wait_for += std::string(wait_for.empty() ? "" : " || ") + "[ $(cat " + shell_quote(f) +
                " 2>/dev/null | wc -l) -lt " + std::to_string(min_lines) + " ]";
  const std::string script = shell_quote(POSA_CLI_PATH) + " " + args +
                             " 2>&1 & pid=$!; n=0; while { " + wait_for +
                             "; } && [ $n -lt 1200 ]; do sleep 0.05; n=$((n+1)); done; "
                             "kill -INT $pid; wait $pid";
  return run_shell("bash -c " + shell_quote(script));
}

}  // namespace posa::testing
