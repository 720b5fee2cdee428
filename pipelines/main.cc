// pavemap: one binary, one subcommand per job or stage. Each subcommand is a thin layer over
// a RunX(options) function in a library; this file only wires them up and turns exceptions
// into one-line messages and exit codes.

#include <glog/logging.h>

#include <CLI/CLI.hpp>
#include <iostream>

#include "core/error.h"
#include "pavemap/version.h"
#include "pipelines/cli_common.h"

int main(int argc, char** argv) {
  google::InitGoogleLogging(argv[0]);
  FLAGS_logtostderr = true;
  FLAGS_colorlogtostderr = false;

  CLI::App app{
      "pavemap: road pavement reconstruction from stereo flights\n"
      "(normal-constrained stereo VO, full BA, dense PLY map, ATE/RDE against GPS)"};
  app.set_version_flag("--version",
                       std::string("pavemap ") + PAVEMAP_VERSION + " (git " +
                           PAVEMAP_GIT_REVISION + ")");
  app.require_subcommand(1);
  pavemap::AddReconstructCommand(&app);
  pavemap::AddBaCommand(&app);
  pavemap::AddBatchCommand(&app);
  pavemap::AddSynthCommand(&app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error);
  } catch (const pavemap::InputError& error) {
    std::cerr << "pavemap: error: " << error.what() << "\n";
    return 1;
  } catch (const std::exception& error) {
    std::cerr << "pavemap: error: " << error.what() << "\n";
    return 2;
  }
  return 0;
}
