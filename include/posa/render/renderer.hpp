#pragma once
// Pictures of a task's MuJoCo scenes with MuJoCo's own renderer, drawn
// offscreen in a headless GL context (gl_context.hpp). A composite's
// copies are drawn side by side: a grid of ceil(sqrt(n)) columns, each
// copy in its own cell, in copy order (row by row, top row first).

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "posa/env/env.hpp"

namespace posa::render {

class GlContext;

// An RGB picture: height rows of width (r, g, b) bytes, top row first.
struct Frame {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // 3 * width * height
};

struct RenderSettings {
  int width = 640, height = 480;  // of the whole frame
  // "track": the model's camera named track where it has one, else
  // posa's tracking camera, which follows the robot's centre of mass (the
  // subtree of the body named torso, or of the first body) from the side;
  // any other name: that camera of the model (an Error listing the
  // model's cameras when there is none).
  std::string camera = "track";
};

// "WxH" (for example 640x480) as a size; an Error naming `what` and the
// text otherwise. Sides from 16 to 4096.
void parse_size(const std::string& text, RenderSettings& settings,
                const std::string& what = "--size");

class SceneRenderer {
 public:
  // For the views of `task` (Env::render_views): an Error when it has none
  // (the task cannot be rendered) or when its views do not share one model.
  // Creates its own GL context, current on the calling thread, where
  // render() must then run.
  SceneRenderer(env::Env& task, const RenderSettings& settings);
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer&) = delete;
  SceneRenderer& operator=(const SceneRenderer&) = delete;

  // Draws the task's current state into `out` (resized once; no
  // allocation afterwards).
  void render(env::Env& task, Frame& out);
  // "egl (llvmpipe ...)": the GL backend and renderer in use.
  [[nodiscard]] std::string gl_description() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace posa::render
