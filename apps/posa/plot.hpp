#pragma once
// Learning-curve plots, shared by `posa plot` and `posa compare`.

#include <filesystem>
#include <string>
#include <vector>

namespace posa::cli {

// The runs (directories holding a progress.csv) in each of dirs: the
// directory itself, or those up to two levels below it, in name order.
std::vector<std::filesystem::path> find_runs(const std::vector<std::filesystem::path>& dirs);

// Draws metric against environment steps for the runs, one colour per
// label (posa compare's LABEL/seedS directories, else the estimator), the
// mean over a label's runs and its 95% Student-t band, into png.
// labels, when given, name each run's group instead.
void plot_runs(const std::vector<std::filesystem::path>& runs, const std::filesystem::path& png,
               const std::string& metric, const std::string& title,
               const std::vector<std::string>& labels = {});

}  // namespace posa::cli
