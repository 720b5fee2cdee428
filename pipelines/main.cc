// pavemap: one binary, one subcommand per job or stage. Each subcommand is a thin layer over
// a RunX(options) function in a library; this file only wires them up and turns exceptions
// into one-line messages and exit codes:
//   0  success
//   1  bad input or configuration (InputError: the message names the file, line/field and
//      what was expected)
//   2  any other failure (I/O error, internal error)
//   CLI11's own codes (>= 100) for command-line syntax errors (unknown option, missing
//   argument), with CLI11's message.

#include <glog/logging.h>
#include <malloc.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <string>

#include "core/error.h"
#include "pavemap/version.h"
#include "pipelines/cli_common.h"

namespace {

// Messages are printed on one line so that scripts and logs can grep them.
std::string OneLine(std::string text) {
  for (char& c : text) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  // Per-frame work allocates and frees the same few-MiB image buffers every frame. With glibc's
  // defaults those come from fresh mmap'd or trimmed-and-regrown pages each time, and the page
  // faults cost a third of the vo stage's CPU (results/vo_speed.md). Keep freed memory for
  // reuse instead: buffers up to 32 MiB come from the heap, and free memory is handed back to
  // the OS only beyond 256 MiB (peak RSS is unchanged: it is the same memory, kept).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // A worker thread's arena lives in 64 MiB heaps, and glibc unmaps a heap as soon as it
  // empties unless more than the top pad would remain: without a pad the map stage's stereo
  // threads refaulted ~30 MiB of transient buffers every keyframe (444k vs 46k page faults,
  // 15.3 vs 10.4 s CPU on 50 keyframes, results/speed_map.md). A 64 MiB pad keeps each
  // thread's heap. (The earlier fix, one arena for all threads, made the vo stage's three
  // threads and the BA's frame re-estimation queue for its lock: the whole pipeline on the
  // 60 s flight 64-66 s with it, 60 s with the pad, outputs identical; peak RSS +150 MiB,
  // the pads, independent of flight length.)
  mallopt(M_TOP_PAD, 64 << 20);
  google::InitGoogleLogging(argv[0]);
  FLAGS_logtostderr = true;
  FLAGS_colorlogtostderr = false;

  CLI::App app{
      "pavemap: road pavement reconstruction from stereo flights\n"
      "(normal-constrained stereo VO, full BA, dense PLY map, ATE/RDE against GPS)"};
  app.set_version_flag("--version", pavemap::VersionString());
  app.require_subcommand(1);
  // Every option of every subcommand shows its default in --help. Subcommands copy the
  // parent's option defaults when they are created, so this must come before them.
  app.option_defaults()->always_capture_default();
  app.footer("Run 'pavemap CMD --help' for the options of one subcommand.");
  // Command-line errors on one line too, in the same form as input errors.
  app.failure_message([](const CLI::App*, const CLI::Error& error) {
    return "pavemap: error: " + OneLine(error.what()) + " (see --help)\n";
  });
  pavemap::AddReconstructCommand(&app);
  pavemap::AddDisparityCommand(&app);
  pavemap::AddVoCommand(&app);
  pavemap::AddBaCommand(&app);
  pavemap::AddBatchCommand(&app);
  pavemap::AddConfigCommand(&app);
  pavemap::AddCheckCommand(&app);
  pavemap::AddEvaluateCommand(&app);
  pavemap::AddSynthCommand(&app);
  pavemap::AddFuseCommand(&app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error);
  } catch (const pavemap::InputError& error) {
    std::cerr << "pavemap: error: " << OneLine(error.what()) << "\n";
    return 1;
  } catch (const std::exception& error) {
    std::cerr << "pavemap: error: " << OneLine(error.what()) << "\n";
    return 2;
  }
  return 0;
}
