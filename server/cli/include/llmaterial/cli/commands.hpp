#pragma once
/// The `simulate` and `demo` subcommands of the CLI (their option structs and runners), kept out
/// of main.cpp so main stays a thin dispatcher.
#include <optional>
#include <string>
#include <vector>

#include "llmaterial/server/identify.hpp"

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

/// Options that choose the reasoner (identify, eval).
struct llm_cli {
  std::string llm = "builtin";  ///< builtin | ollama | openai
  /// --llm-config FILE, else $LLMATERIAL_CONFIG, else $XDG_CONFIG_HOME/llmaterial/config.json or
  /// ~/.config/llmaterial/config.json when it exists (docs/configuration.md).
  std::string config;
  bool llm_given = false;       ///< --llm was on the command line (it overrides the config's backend)
  bool endpoint_given = false;  ///< --ollama-url/--openai-url/--model/--api-key given: they define the endpoint
  std::optional<llm_settings> config_settings;  ///< the config file's "llm" endpoints, when it has any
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

/// Prints "llmaterial: error: <message>" (one line on stderr) and returns `code`.
int fail_line(const std::string& message, int code = 2);
/// The same for a pipeline error, with the CLI's exit codes: 1 internal, 3 no target, 2 otherwise.
int fail_with(const pipeline_error& e);

void add_llm_options(CLI::App* cmd, llm_cli& o);
/// The endpoint settings `o` selects (empty endpoints for builtin).
llm_settings to_llm_settings(const llm_cli& o);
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
int run_demo(const demo_cli& o);

}  // namespace llmaterial::server
