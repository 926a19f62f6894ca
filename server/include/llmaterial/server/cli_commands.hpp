#pragma once
/// The `simulate` and `demo` subcommands of the CLI (their option structs and runners), kept out
/// of main.cpp so main stays a thin dispatcher.
#include <string>

namespace CLI {
class App;
}

namespace llmaterial::server {

struct simulate_cli {
  std::string scene;       ///< scene JSON file
  std::string preset;      ///< or a built-in preset name
  std::string out;
  std::string layout = "raw";
  std::string iq;
  int frames = 0;          ///< 0 = the scene's own
  long long seed = -1;     ///< < 0 = the scene's own
  double noise_std = -1;   ///< < 0 = the scene's own
  bool per_object = false;
  bool no_background = false;
  bool no_calibration = false;
  bool json = false;
};

struct demo_cli {
  std::string out;         ///< dataset directory (default: a fresh temporary directory)
  std::string layout = "raw";
  std::string preset = "paper";  ///< built-in scene to simulate
  bool json = false;
};

void add_simulate_options(CLI::App* cmd, simulate_cli& o);
void add_demo_options(CLI::App* cmd, demo_cli& o);
/// Exit codes as main.cpp: 0 ok, 1 internal, 2 bad input.
int run_simulate(const simulate_cli& o);
int run_demo(const demo_cli& o);

}  // namespace llmaterial::server
