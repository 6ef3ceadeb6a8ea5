#include <filesystem>

#include "posa/core/error.hpp"
#include "posa/env/mujoco/mujoco_env.hpp"

namespace posa::env {

namespace fs = std::filesystem;

std::string resolve_model_file(const std::string& task, const std::string& xml_file,
                               const std::string& own_file) {
  // posa's own model keeps the path it always had (the model cache's key).
  if (xml_file.empty()) return model_dir() + "/" + own_file;
  std::error_code ec;
  const fs::path given(xml_file);
  if (fs::is_regular_file(given, ec)) return fs::absolute(given).lexically_normal().string();
  const bool bare = !given.has_parent_path() && !given.is_absolute();
  const std::string in_models = model_dir() + "/" + xml_file;
  if (bare && fs::is_regular_file(in_models, ec)) return in_models;
  std::string where;
  if (!given.is_absolute()) where = " in the working directory";
  if (bare) where += " or in " + model_dir();
  throw Error(task + ": model file '" + xml_file + "' not found" + where);
}

}  // namespace posa::env
