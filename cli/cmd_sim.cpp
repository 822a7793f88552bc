// uniwm sim {generate, contact-sheet}: the built-in procedural benchmark.
#include <chrono>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli/commands.h"
#include "planner/progress_line.h"
#include "sim/generator.h"
#include "worldmodel/error.h"

namespace uniwm::cli {

void add_sim_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("sim", "Built-in procedural benchmark: generate, contact-sheet");
  group->require_subcommand(1);
  {
    auto* cmd = group->add_subcommand("generate", "Write a dataset of one style in the visualnav-transformer layout");
    struct Opts {
      std::string style = "corridor", out, format = "png", benchmark = "v1";
      sim::GenerateConfig cfg;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--benchmark", o->benchmark, "v1: shortest paths between random points; v2: driven along free space as the paper's datasets were, evaluated as tasks of at most --task-steps")
        ->check(CLI::IsMember({"v1", "v2"}))
        ->capture_default_str();
    cmd->add_option("--first-world", o->cfg.first_world, "number the worlds from this one (a test set in worlds the training set never saw)")
        ->capture_default_str();
    cmd->add_option("--task-steps", o->cfg.task_steps, "v2: steps of each evaluation task")->capture_default_str();
    cmd->add_option("--style", o->style, "corridor, office, campus, park (in-domain) or offroad (held out)")->capture_default_str();
    cmd->add_option("--trajectories", o->cfg.trajectories, "number of trajectories")->capture_default_str();
    cmd->add_option("--seed", o->cfg.seed, "random seed")->capture_default_str();
    cmd->add_option("--out", o->out, "output dataset folder")->required();
    cmd->add_option("--size", o->cfg.render.width, "image size (square)")->capture_default_str();
    cmd->add_option("--per-world", o->cfg.trajectories_per_world, "trajectories per generated world")->capture_default_str();
    cmd->add_option("--step", o->cfg.trajectory.step_length, "step length in metres")->capture_default_str();
    cmd->add_option("--format", o->format, "png or jpg")->capture_default_str();
    cmd->callback([&run, o] {
      run = [o] {
        o->cfg.style = sim::parse_style(o->style);
        o->cfg.benchmark = o->benchmark == "v2" ? 2 : 1;
        o->cfg.render.height = o->cfg.render.width;
        if (o->format != "png" && o->format != "jpg") throw UsageError("--format must be png or jpg");
        o->cfg.format = o->format == "png" ? dataset::ImageFormat::Png : dataset::ImageFormat::Jpeg;
        const auto t0 = std::chrono::steady_clock::now();
        planner::ProgressLine progress;
        sim::generate_dataset(o->cfg, o->out, [&](int done, int total) {
          const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          progress.update(o->style + ": " + std::to_string(done) + "/" + std::to_string(total) + " trajectories, " +
                              std::to_string(static_cast<int>(done / std::max(s, 1e-9))) + "/s, ETA " +
                              std::to_string(static_cast<int>(s / done * (total - done))) + " s",
                          done, total);
        });
        progress.finish();
        std::cerr << "wrote " << o->out << "\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("contact-sheet", "PNG of a few frames from every style (one row per style)");
    auto out = std::make_shared<std::string>();
    auto seed = std::make_shared<std::uint64_t>(1);
    auto size = std::make_shared<int>(128);
    cmd->add_option("--out", *out, "output .png")->required();
    cmd->add_option("--seed", *seed, "random seed")->capture_default_str();
    cmd->add_option("--size", *size, "frame size")->capture_default_str();
    cmd->callback([&run, out, seed, size] {
      run = [out, seed, size] {
        const int cols = 6;
        std::vector<cv::Mat> rows;
        for (sim::Style style : {sim::Style::Corridor, sim::Style::Office, sim::Style::Campus, sim::Style::Park, sim::Style::Offroad}) {
          const sim::World world = sim::World::generate(style, *seed);
          sim::RenderConfig rc;
          rc.width = rc.height = *size;
          const sim::Renderer renderer(world, rc);
          std::mt19937_64 rng(*seed);
          auto poses = sim::sample_trajectory(world, rng, sim::TrajectoryConfig{});
          if (!poses) throw Error("contact sheet: no trajectory in the " + sim::style_name(style) + " world");
          std::vector<cv::Mat> frames;
          for (int k = 0; k < cols; ++k) {
            cv::Mat f;
            renderer.render((*poses)[k * (poses->size() - 1) / (cols - 1)], f);
            frames.push_back(f);
          }
          cv::Mat row;
          cv::hconcat(frames, row);
          cv::Mat label(row.rows, 110, CV_8UC3, cv::Scalar(255, 255, 255));
          cv::putText(label, sim::style_name(style), {6, row.rows / 2}, cv::FONT_HERSHEY_SIMPLEX, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
          cv::hconcat(std::vector<cv::Mat>{label, row}, row);
          rows.push_back(row);
        }
        cv::Mat sheet;
        cv::vconcat(rows, sheet);
        if (!cv::imwrite(*out, sheet)) throw Error(*out + ": cannot write");
      };
    });
  }
}

}  // namespace uniwm::cli
