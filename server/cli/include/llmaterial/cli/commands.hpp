#pragma once
/// The subcommands of the `llmaterial` CLI: one option struct, one add_*_options and one run_*
/// per subcommand (one file each in cli/src/), and the option groups they share (common.cpp).
/// main.cpp only dispatches. Exit codes: 0 ok, 1 internal, 2 bad input, 3 nothing to measure
/// (exit_code, the one mapping from pipeline::error_kind).
#include <optional>
#include <string>
#include <vector>

#include "llmaterial/ingest/dca1000_link.hpp"
#include "llmaterial/llm/llm.hpp"
#include "llmaterial/pipeline/identify.hpp"
#include "llmaterial/sim/scene_json.hpp"

namespace CLI {
class App;
class Validator;
}

namespace llmaterial::cli {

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

/// Options that choose the reasoner (identify, eval).
struct llm_cli {
  std::string llm = "builtin";  ///< builtin | ollama | openai
  /// --llm-config FILE, else $LLMATERIAL_CONFIG, else $XDG_CONFIG_HOME/llmaterial/config.json or
  /// ~/.config/llmaterial/config.json when it exists (docs/configuration.md).
  std::string config;
  bool llm_given = false;       ///< --llm was on the command line (it overrides the config's backend)
  bool endpoint_given = false;  ///< --ollama-url/--openai-url/--model/--api-key given: they define the endpoint
  std::optional<llm::llm_settings> config_settings;  ///< the config file's "llm" endpoints, when it has any
  std::string ollama_url = "http://127.0.0.1:11434";
  std::string openai_url = "http://127.0.0.1:8080";
  std::string model;            ///< default: deepseek-r1:14b (Ollama, as in the paper) / server default (OpenAI)
  std::string api_key;          ///< default: $OPENAI_API_KEY
  double first_token_timeout_s = 120;
  double total_timeout_s = 600;
};

/// Options that locate the knowledge base.
struct kb_cli {
  std::string db;               ///< default: default_kb_path()
  std::string embedder = "builtin";
  std::string embed_model;      ///< for ollama/openai embedders
  int top_k = 6;
  bool no_builtin_docs = false;
};

struct kb_command_cli {
  kb_cli kb;
  llm_cli endpoints;            ///< URLs for remote embedders
  std::vector<std::string> files;
  std::string remove;           ///< id or name
  std::string query;
  double fresnel = -1;          ///< kb search --fresnel: also rank by the fact index (Γ_f, σ below)
  double fresnel_sigma = 0.03;
  bool json = false;
};

struct eval_cli {
  std::string dataset;
  bool no_rag = false;
  bool json = false;
  llm_cli llm;
  kb_cli kb;
};

/// An option value that must be a finite number in [lo, hi] (CLI11's Range lets NaN through).
CLI::Validator finite_number(double lo, double hi);
/// An option value that must not be the empty string (`--kb ""`, `--geometry ""`).
CLI::Validator non_empty();
/// Prints "llmaterial: error: <message>" (one line on stderr) and returns `code`.
int fail_line(const std::string& message, int code = 2);
/// The exit code of an error kind: 1 internal, 3 no_target, 4 device (the radar or the
/// capture card), 2 otherwise.
int exit_code(pipeline::error_kind kind) noexcept;
/// fail_line(e.text(), exit_code(e.kind)).
int fail_with(const pipeline::error& e);

/// Where the knowledge base lives and how it embeds (from kb_cli + the endpoint options).
struct kb_options {
  std::filesystem::path db;          ///< empty = pipeline::default_kb_path()
  bool builtin_docs = true;
  std::string embedder = "builtin";  ///< builtin | ollama | openai
  std::optional<llm::llm_endpoint> embed_endpoint;
  rag::retrieval_options retrieval;
};
/// Makes the embedder and opens the knowledge base (warnings from model discovery kept).
pipeline::result<pipeline::knowledge_base> open_kb(const kb_options& o);

/// Options that read a capture (analyze, calibrate, identify).
struct capture_cli {
  std::string capture, cfg, background, layout = "", iq = "";
  int lanes = 0;
  double hint_range_m = 0, hint_angle_deg = 1e9;
  double min_range_m = 0.2, max_range_m = 5.0, max_angle_deg = 60.0;
  std::string doa = "capon";
};
void add_capture_options(CLI::App* cmd, capture_cli& o, bool with_capture_arg = true);
/// The measure options the capture options select. Errors: invalid_argument naming the option.
pipeline::result<pipeline::measure_options> to_measure_options(const capture_cli& o);
/// Reads the capture, its .cfg and the background they name.
struct loaded_inputs {
  dsp::radar_config cfg;
  pipeline::capture_data capture;
  std::optional<pipeline::capture_data> background;
};
pipeline::result<loaded_inputs> load_inputs(const capture_cli& o);

struct analyze_cli {
  capture_cli capture;
  std::string calibration, geometry, reference, maps;
  bool json = false;
};
struct calibrate_cli {
  capture_cli capture;
  double sphere_diameter_m = 0;
  std::string out;
  bool json = false;
};
/// Analyze options → pipeline inputs (reads calibration, reference and geometry).
struct analyze_inputs {
  loaded_inputs in;
  std::optional<pipeline::capture_data> reference;
  pipeline::analyze_options options;
};
pipeline::result<analyze_inputs> load_analyze_inputs(const analyze_cli& o);
/// Analyses what load_analyze_inputs read (binds the background/reference pointers first).
pipeline::result<pipeline::analysis> analyze_from(analyze_inputs& a);
void add_analyze_options(CLI::App* cmd, analyze_cli& o);  ///< without --json and --maps (analyze adds them)
int run_analyze(const analyze_cli& o);
void add_calibrate_options(CLI::App* cmd, calibrate_cli& o);
int run_calibrate(const calibrate_cli& o);

struct identify_cli {
  analyze_cli analyze;
  bool no_rag = false;
  llm_cli llm;
  kb_cli kb;
};
void add_identify_options(CLI::App* cmd, identify_cli& o);
int run_identify(identify_cli o);

/// `llmaterial serve`: the daemon (daemon/server.hpp has the settings it fills).
struct serve_cli {
  std::string config;          ///< daemon config JSON (config/llmaterial.json is the example)
  std::string host, token_file, kb, data_dir;
  int port = -1;               ///< -1 = from the config (default 8750)
  int workers = 0;             ///< 0 = from the config (default: one per core)
  bool demo = false;           ///< prepare a demo calibration and captures in the data directory
  llm_cli llm;
};
void add_serve_options(CLI::App* cmd, serve_cli& o);
int run_serve(serve_cli o);

/// `llmaterial emulate`: a DCA1000 (and with --pty the radar's CLI) without hardware.
struct emulate_cli {
  std::string capture;           ///< empty = simulate `object` of the demo scene
  std::string object = "ceramic_mug";
  std::string cfg;               ///< empty = the demo's (config/iwr6843isk_paper.cfg)
  ingest::dca1000_address address{"127.0.0.2", "127.0.0.1", 4096, 4098};
  double fps = -1;               ///< < 0 = the cfg's frame periodicity
  double rate_mbps = 0;
  double loss = 0, reorder = 0, duplicate = 0;
  int burst = 1;
  long long seed = 1;
  bool once = false;
  std::string pty;               ///< link path of the emulated radar CLI; empty = none
  std::string daemon;            ///< start the source in this daemon
  std::string token_file;
  double seconds = 0;            ///< 0 = until Ctrl-C
};
void add_emulate_options(CLI::App* cmd, emulate_cli& o);
int run_emulate(const emulate_cli& o);

/// `llmaterial record`: a DCA1000 capture to a .bin file with a loss report.
struct record_cli {
  std::string cfg, out, serial_port;
  ingest::dca1000_address address;
  double packet_delay_us = 25;
  long long frames = 0;          ///< 0 = until --seconds or Ctrl-C
  double seconds = 0;
  int stop_grace_ms = 2500;
  bool json = false;
};
void add_record_options(CLI::App* cmd, record_cli& o);
int run_record(const record_cli& o);

void add_llm_options(CLI::App* cmd, llm_cli& o);
/// The endpoint settings `o` selects (empty endpoints for builtin).
llm::llm_settings to_llm_settings(const llm_cli& o);
/// Reads the LLM config file (--llm-config, $LLMATERIAL_CONFIG, or the XDG default when present):
/// {"llm": {"backend": "builtin|ollama|openai", "endpoints": [...], "max_retries_invalid",
/// "unhealthy_for_s"}} in the shape of llm_settings_from_json. Sets o.llm from it unless --llm was
/// given, and o.config_settings. Errors name the file and the key.
tl::expected<void, std::string> load_llm_config(llm_cli& o);
kb_options to_kb_options(const kb_cli& kb, const llm_cli& endpoints);
void add_kb_options(CLI::App* cmd, kb_cli& o);
/// `kb add|list|remove|search|reindex` under `parent`; returns the five subcommands in that order.
std::vector<CLI::App*> add_kb_commands(CLI::App* parent, kb_command_cli& o);
int run_kb(const std::vector<CLI::App*>& commands, const kb_command_cli& o);
void add_eval_options(CLI::App* cmd, eval_cli& o);
int run_eval(const eval_cli& o);

void add_simulate_options(CLI::App* cmd, simulate_cli& o);
void add_demo_options(CLI::App* cmd, demo_cli& o);
/// Exit codes as main.cpp: 0 ok, 1 internal, 2 bad input.
int run_simulate(const simulate_cli& o);
/// --layout/--iq for the dataset writer. Errors name the option.
tl::expected<sim::write_options, std::string> make_write_options(const std::string& layout, const std::string& iq);
/// A number with `prec` significant digits.
std::string fmt(double v, int prec = 3);
int run_demo(const demo_cli& o);

}  // namespace llmaterial::cli
