// `posa record --run DIR --out FILE.mp4|FILE.gif`: videos of the saved
// policy (algo/record.hpp), drawn with MuJoCo's renderer headless.

#include "posa/algo/record.hpp"

#include <cstdio>
#include <filesystem>

#include "commands.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/render/video.hpp"

namespace posa::cli {
namespace {

struct RecordOptions {
  std::string run, out, size = "640x480";
  bool best = false;
  algo::RecordSettings settings;
};

int run_record(RecordOptions& opt) {
  render::parse_size(opt.size, opt.settings.view);
  render::video_format(opt.out);
  const std::filesystem::path dir(opt.run);
  algo::SavedPolicy saved = opt.best ? algo::read_best_policy(dir) : algo::read_policy(dir);
  auto task = algo::make_task(saved.spec);
  render::SceneRenderer renderer(*task, opt.settings.view);
  const algo::Recording rec = algo::record_video(saved, *task, opt.settings, renderer, opt.out);
  std::printf(
      "%s: %d %s episode(s) of %s after %ld steps, %d frames at %.2f fps (every %d steps)\n",
      opt.out.c_str(), opt.settings.episodes,
      opt.settings.deterministic ? "deterministic" : "stochastic", saved.spec.env.c_str(),
      saved.total_steps, rec.frames, rec.fps, rec.stride);
  std::printf("  drawing %.1f ms per frame (%s), encoding %.1f ms per frame\n",
              1e3 * rec.draw_seconds / rec.frames, renderer.gl_description().c_str(),
              1e3 * rec.sink_seconds / rec.frames);
  for (std::size_t k = 0; k < rec.episodes.size(); ++k)
    std::printf("  episode %zu: return %.2f over %d steps%s\n", k, rec.episodes[k].episode_return,
                rec.episodes[k].length, rec.episodes[k].cut ? " (cut at --max-steps)" : "");
  return 0;
}

}  // namespace

void register_record(CLI::App& app) {
  auto opt = std::make_shared<RecordOptions>();
  opt->settings.seed = 12345;  // posa eval's: recorded episode k is evaluated episode k
  CLI::App* sub = app.add_subcommand("record", "Record a video of a saved policy");
  sub->add_option("--run", opt->run, "Run directory (holding checkpoint.posa)")->required();
  sub->add_option("--out", opt->out, "Video file: .mp4 (H.264) or .gif")->required();
  sub->add_option("--episodes", opt->settings.episodes, "Episodes, one after another")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  sub->add_flag("--deterministic", opt->settings.deterministic, "Act with the policy mean");
  sub->add_option("--size", opt->size, "Frame size WIDTHxHEIGHT")->capture_default_str();
  sub->add_option("--camera", opt->settings.view.camera,
                  "A camera of the model, or track (follows the torso)")
      ->capture_default_str();
  sub->add_option("--fps", opt->settings.fps,
                  "Frames per second wanted (the video keeps real time: the nearest rate that "
                  "draws every k-th step)")
      ->check(CLI::Range(1.0, 1000.0))
      ->capture_default_str();
  sub->add_option("--max-steps", opt->settings.max_steps,
                  "Cut each episode after this many steps (0: to its end)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_flag("--best", opt->best, "The best evaluated policy (best.posa) instead of the last");
  sub->add_option("--seed", opt->settings.seed, "Seed of the episodes (posa eval's by default)")
      ->capture_default_str();
  add_command(sub, [opt] { return run_record(*opt); });
}

}  // namespace posa::cli
