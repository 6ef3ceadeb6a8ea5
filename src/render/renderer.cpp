#include "posa/render/renderer.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "posa/core/error.hpp"
#include "posa/render/gl_context.hpp"

namespace posa::render {
namespace {

constexpr int kMinSide = 16, kMaxSide = 4096;
// Geoms a scene may hold: posa's largest model (Humanoid) has 20 bodies
// and about 20 geoms; a composite is drawn one copy at a time.
constexpr int kMaxGeoms = 2000;
// The tracking camera: distance in robot radii (robot_radius), elevation
// in degrees (negative: from above).
constexpr double kTrackDistance = 3.5, kTrackElevation = -12.0;

int parse_side(const std::string& text, const std::string& whole, const std::string& what) {
  std::size_t used = 0;
  int v = 0;
  try {
    v = std::stoi(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  POSA_REQUIRE(used == text.size() && !text.empty(),
               what + " must be WIDTHxHEIGHT (for example 640x480), got '" + whole + "'");
  POSA_REQUIRE(v >= kMinSide && v <= kMaxSide,
               what + " sides must be from " + std::to_string(kMinSide) + " to " +
                   std::to_string(kMaxSide) + ", got '" + whole + "'");
  return v;
}

std::string camera_names(const mjModel& m) {
  std::string names;
  for (int i = 0; i < m.ncam; ++i) {
    if (!names.empty()) names += ", ";
    names += mj_id2name(&m, mjOBJ_CAMERA, i);
  }
  return names.empty() ? "none" : names;
}

// The radius of the robot in its initial pose: the largest distance from
// the centre of mass to the bounding sphere of a geom (planes, which are
// the floor, left out; mjModel.stat.extent counts them).
double robot_radius(const mjModel& m) {
  mjData* d = mj_makeData(&m);
  mj_forward(&m, d);
  const mjtNum* com = d->subtree_com;  // of the world body: the whole model
  double radius = 0.0;
  for (int g = 0; g < m.ngeom; ++g) {
    if (m.geom_type[g] == mjGEOM_PLANE) continue;
    const mjtNum* p = d->geom_xpos + 3 * g;
    const double r =
        std::sqrt((p[0] - com[0]) * (p[0] - com[0]) + (p[1] - com[1]) * (p[1] - com[1]) +
                  (p[2] - com[2]) * (p[2] - com[2]));
    radius = std::max(radius, r + m.geom_rbound[g]);
  }
  mj_deleteData(d);
  return radius > 0.0 ? radius : 1.0;
}

mjvCamera make_camera(const mjModel& m, const std::string& name) {
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  const int id = mj_name2id(&m, mjOBJ_CAMERA, name.c_str());
  if (id >= 0) {
    cam.type = mjCAMERA_FIXED;
    cam.fixedcamid = id;
    return cam;
  }
  POSA_REQUIRE(name == "track", "the model has no camera '" + name +
                                    "' (its cameras: " + camera_names(m) + "; or use track)");
  POSA_REQUIRE(m.nbody > 1, "the model has no body to track");
  // Follows the centre of mass of the torso's subtree (the whole robot),
  // from the side and a little above, at a distance that fits the model.
  const int torso = mj_name2id(&m, mjOBJ_BODY, "torso");
  cam.type = mjCAMERA_TRACKING;
  cam.trackbodyid = torso >= 0 ? torso : 1;
  cam.distance = kTrackDistance * robot_radius(m);
  cam.elevation = kTrackElevation;
  cam.azimuth = 90.0;
  return cam;
}

}  // namespace

void parse_size(const std::string& text, RenderSettings& settings, const std::string& what) {
  const std::size_t x = text.find('x');
  POSA_REQUIRE(x != std::string::npos,
               what + " must be WIDTHxHEIGHT (for example 640x480), got '" + text + "'");
  settings.width = parse_side(text.substr(0, x), text, what);
  settings.height = parse_side(text.substr(x + 1), text, what);
}

struct SceneRenderer::Impl {
  std::unique_ptr<GlContext> gl;
  mjModel* model = nullptr;  // a copy of the task's, with an offscreen buffer of the frame's size
  mjvScene scene;
  mjrContext context;
  mjvOption option;
  mjvCamera camera;
  int width = 0, height = 0, views = 0, columns = 1, rows = 1;
  std::vector<std::uint8_t> bottom_up;  // what mjr_readPixels returns

  ~Impl() {
    if (model == nullptr) return;
    mjr_freeContext(&context);
    mjv_freeScene(&scene);
    mj_deleteModel(model);
  }
};

SceneRenderer::SceneRenderer(env::Env& task, const RenderSettings& settings)
    : impl_(std::make_unique<Impl>()) {
  const std::vector<env::RenderView> views = task.render_views();
  POSA_REQUIRE(!views.empty(),
               "the task " + task.id() + " has no MuJoCo model: it cannot be rendered");
  for (const env::RenderView& v : views)
    POSA_REQUIRE(v.model == views.front().model,
                 "the views of " + task.id() + " do not share one model: cannot draw them");
  Impl& r = *impl_;
  r.width = settings.width;
  r.height = settings.height;
  r.views = static_cast<int>(views.size());
  r.columns = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(r.views))));
  r.rows = (r.views + r.columns - 1) / r.columns;
  r.gl = make_gl_context();
  r.model = mj_copyModel(nullptr, views.front().model);
  POSA_REQUIRE(r.model != nullptr, "cannot copy the model of " + task.id() + " for rendering");
  r.model->vis.global.offwidth = r.width;
  r.model->vis.global.offheight = r.height;
  mjv_defaultScene(&r.scene);
  mjv_makeScene(r.model, &r.scene, kMaxGeoms);
  mjr_defaultContext(&r.context);
  mjr_makeContext(r.model, &r.context, mjFONTSCALE_100);
  mjr_setBuffer(mjFB_OFFSCREEN, &r.context);
  POSA_REQUIRE(r.context.offWidth == r.width && r.context.offHeight == r.height,
               "the GL driver gave a " + std::to_string(r.context.offWidth) + "x" +
                   std::to_string(r.context.offHeight) + " offscreen buffer, not " +
                   std::to_string(r.width) + "x" + std::to_string(r.height));
  mjv_defaultOption(&r.option);
  r.camera = make_camera(*r.model, settings.camera);
  r.bottom_up.resize(static_cast<std::size_t>(3 * r.width * r.height));
}

SceneRenderer::~SceneRenderer() = default;

std::string SceneRenderer::gl_description() const {
  return impl_->gl->backend() + " (" + impl_->gl->renderer() + ")";
}

void SceneRenderer::render(env::Env& task, Frame& out) {
  Impl& r = *impl_;
  const std::vector<env::RenderView> views = task.render_views();
  POSA_REQUIRE(static_cast<int>(views.size()) == r.views,
               "the task " + task.id() + " changed its number of views");
  const mjrRect whole{0, 0, r.width, r.height};
  mjr_rectangle(whole, 0.0F, 0.0F, 0.0F, 1.0F);
  const int cell_w = r.width / r.columns, cell_h = r.height / r.rows;
  for (int i = 0; i < r.views; ++i) {
    const int column = i % r.columns, row = i / r.columns;
    // mjrRect counts rows from the bottom.
    const mjrRect cell{column * cell_w, r.height - (row + 1) * cell_h, cell_w, cell_h};
    mjData* data = views[static_cast<std::size_t>(i)].data;
    // MuJoCo's tracking camera eases towards the body (a fraction of the
    // way per update, starting from the origin): placed on it instead, it
    // follows each copy exactly and does not depend on what was drawn before.
    if (r.camera.type == mjCAMERA_TRACKING)
      for (int k = 0; k < 3; ++k)
        r.camera.lookat[k] = data->subtree_com[3 * r.camera.trackbodyid + k];
    mjv_updateScene(r.model, data, &r.option, nullptr, &r.camera, mjCAT_ALL, &r.scene);
    mjr_render(cell, &r.scene, &r.context);
  }
  mjr_readPixels(r.bottom_up.data(), nullptr, whole, &r.context);
  out.width = r.width;
  out.height = r.height;
  out.rgb.resize(r.bottom_up.size());
  const auto row_bytes = static_cast<std::size_t>(3 * r.width);
  for (int y = 0; y < r.height; ++y)
    std::memcpy(out.rgb.data() + static_cast<std::size_t>(y) * row_bytes,
                r.bottom_up.data() + static_cast<std::size_t>(r.height - 1 - y) * row_bytes,
                row_bytes);
}

}  // namespace posa::render
