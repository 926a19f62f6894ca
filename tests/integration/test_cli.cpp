// The `llmaterial` binary as a user runs it: bad input gives exit code 2 and one clear line on
// stderr that says what and where — no stack trace, no crash, no hang.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "fake_ollama.hpp"
#include "fake_openai.hpp"

namespace fs = std::filesystem;

namespace {

struct run_result {
  int exit_code = -1;
  std::string out;
  std::string err;
};

// Runs the CLI with a shell command line; stdout and stderr captured separately.
run_result run_cli(const std::string& args) {
  static int counter = 0;
  const fs::path err_file = fs::temp_directory_path() / ("llmaterial-cli-err-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  const std::string cmd = "timeout 120 " + std::string(LLMATERIAL_CLI) + " " + args + " 2>" + err_file.string();
  run_result r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_file);
  std::ostringstream os;
  os << e.rdbuf();
  r.err = os.str();
  fs::remove(err_file);
  return r;
}

fs::path workdir() {
  static const fs::path d = [] {
    fs::path p = fs::temp_directory_path() / ("llmaterial-cli-" + std::to_string(::getpid()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
  }();
  return d;
}

void write(const fs::path& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary);
  f << s;
}

const std::string paper_cfg = std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg";

// One line, prefixed, naming `needle`.
void expect_one_clear_line(const run_result& r, const std::string& needle, int code = 2) {
  EXPECT_EQ(r.exit_code, code) << r.err;
  EXPECT_EQ(r.err.rfind("llmaterial: error: ", 0), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
}

}  // namespace

TEST(Cli, EmptyCaptureFile) {
  write(workdir() / "empty.bin", "");
  expect_one_clear_line(run_cli("analyze " + (workdir() / "empty.bin").string() + " --cfg " + paper_cfg), "empty (0 bytes)");
}

TEST(Cli, MissingCaptureFile) {
  expect_one_clear_line(run_cli("analyze /nonexistent/x.bin --cfg " + paper_cfg), "/nonexistent/x.bin: no such file");
}

TEST(Cli, CaptureShorterThanOneFrame) {
  write(workdir() / "short.bin", std::string(1000, '\x01'));
  expect_one_clear_line(run_cli("analyze " + (workdir() / "short.bin").string() + " --cfg " + paper_cfg), "393216");
}

TEST(Cli, GarbageConfig) {
  write(workdir() / "garbage.cfg", "this is not\na radar config 1 2 3\n");
  write(workdir() / "frame.bin", std::string(393216, '\0'));
  const auto r = run_cli("analyze " + (workdir() / "frame.bin").string() + " --cfg " + (workdir() / "garbage.cfg").string());
  expect_one_clear_line(r, "garbage.cfg");
}

TEST(Cli, BinaryFileGivenAsConfig) {
  write(workdir() / "frame.bin", std::string(393216, '\0'));
  const auto f = (workdir() / "frame.bin").string();
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + f), "not a text .cfg");
}

TEST(Cli, NanAndNegativeGeometry) {
  write(workdir() / "frame.bin", std::string(393216, '\0'));
  const auto f = (workdir() / "frame.bin").string();
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg +
                                " --geometry '{\"shape\":\"cylinder\",\"radius_m\":-0.03,\"height_m\":0.1}'"),
                        "radius_m");
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg +
                                " --geometry '{\"shape\":\"sphere\",\"radius_m\":NaN}'"),
                        "not valid JSON");
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg + " --geometry '{\"shape\":\"cone\",\"radius_m\":1}'"),
                        "not one of sphere, cylinder, plate, box");
  // The optional container keys are checked too.
  const std::string cyl = "\"shape\":\"cylinder\",\"radius_m\":0.04,\"height_m\":0.1";
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg + " --geometry '{" + cyl + ",\"hollow\":\"yes\"}'"),
                        "geometry.hollow must be true or false");
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg + " --geometry '{" + cyl +
                                ",\"hollow\":true,\"solid\":true}'"),
                        "contradict");
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg + " --geometry '{" + cyl + ",\"wall_thickness_m\":3}'"),
                        "wall_thickness_m must be a finite number in (0, 0.05) metres (got 3)");
  expect_one_clear_line(run_cli("analyze " + f + " --cfg " + paper_cfg + " --geometry '{" + cyl +
                                ",\"solid\":true,\"wall_thickness_m\":0.003}'"),
                        "says it is solid");
}

TEST(Cli, AllZeroCaptureHasNoTarget) {
  write(workdir() / "zeros.bin", std::string(2 * 393216, '\0'));
  const auto r = run_cli("analyze " + (workdir() / "zeros.bin").string() + " --cfg " + paper_cfg);
  expect_one_clear_line(r, "zeros.bin", 3);
}

TEST(Cli, CalibrationMismatchIsRefused) {
  const fs::path d = workdir() / "mismatch";
  auto sim = run_cli("simulate --preset calibration --out " + d.string());
  ASSERT_EQ(sim.exit_code, 0) << sim.err;
  // The sphere capture is in the single-capture layout of write_object_dataset: calibration/sphere.bin.
  auto cal = run_cli("calibrate " + (d / "calibration" / "sphere.bin").string() + " --cfg " + (d / "radar.cfg").string() +
                     " --background " + (d / "background.bin").string() + " --sphere-diameter-m 0.063 --out " +
                     (d / "cal.json").string());
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  // Same capture bytes, but a config with another RX gain: the RF chain differs.
  std::ifstream in(d / "radar.cfg");
  std::ostringstream os;
  os << in.rdbuf();
  std::string text = os.str();
  const auto pos = text.find(" 0 0 158");
  ASSERT_NE(pos, std::string::npos);
  text.replace(pos, 8, " 0 0 30 ");
  write(d / "other.cfg", text);
  const auto r = run_cli("analyze " + (d / "calibration" / "sphere.bin").string() + " --cfg " + (d / "other.cfg").string() +
                         " --calibration " + (d / "cal.json").string());
  expect_one_clear_line(r, "rx_gain=158");
}

TEST(Cli, AnalyzeJsonHasTheContractKeys) {
  const fs::path d = workdir() / "contract";
  ASSERT_EQ(run_cli("simulate --preset calibration --out " + d.string()).exit_code, 0);
  const auto cal = run_cli("calibrate " + (d / "calibration" / "sphere.bin").string() + " --cfg " + (d / "radar.cfg").string() +
                           " --background " + (d / "background.bin").string() +
                           " --sphere-diameter-m 0.063 --out " + (d / "cal.json").string());
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  const auto r = run_cli("analyze " + (d / "objects" / "calibration_sphere" / "capture.bin").string() + " --cfg " +
                         (d / "radar.cfg").string() + " --background " + (d / "background.bin").string() +
                         " --calibration " + (d / "cal.json").string() +
                         " --geometry '{\"shape\":\"sphere\",\"radius_m\":0.0315}' --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  for (const char* k : {"capture", "parameters", "uncertainty", "flags"}) EXPECT_TRUE(j.contains(k)) << k;
  for (const char* k : {"range_m", "velocity_mps", "angle_deg", "snr_db", "rcs_m2", "reflection_coefficient",
                        "fresnel_coefficient", "relative_permittivity"}) {
    EXPECT_TRUE(j["parameters"].contains(k)) << k;
    EXPECT_TRUE(j["uncertainty"].contains(k)) << k;
  }
  // A metal sphere measured against its own calibration: conductor-like, Γ_f ≈ 1.
  EXPECT_TRUE(j["flags"]["conductor_like"].get<bool>());
  EXPECT_NEAR(j["parameters"]["fresnel_coefficient"].get<double>(), 1.0, 0.12);
  EXPECT_TRUE(j["parameters"]["relative_permittivity"].is_null());
}

TEST(Cli, LlmBackendAndEndpointsFromTheConfigFile) {
  // The backend and its endpoints come from a config file (--llm-config or $LLMATERIAL_CONFIG);
  // --llm on the command line overrides the backend; a bad file is one clear line.
  llmaterial::test::fake_ollama fake;
  fake.set_models({"qwen3:8b"});
  const nlohmann::json answer = {{"material", "aluminium"}, {"category", "metal"}, {"confidence", 0.9},
                                 {"candidates", {{{"material", "aluminium"}, {"category", "metal"}, {"score", 0.9}}}},
                                 {"reasoning", {"1. Γ_f ≈ 1: a conductor."}}, {"cited_chunk_ids", nlohmann::json::array()}};
  fake.set_default_chat(llmaterial::test::fake_ollama::answer(answer.dump()));
  const fs::path d = workdir() / "llmconfig";
  ASSERT_EQ(run_cli("simulate --preset calibration --out " + d.string()).exit_code, 0);
  const std::string config = (d / "config.json").string();
  write(config, nlohmann::json{{"llm", {{"backend", "ollama"},
                                        {"endpoints", {{{"kind", "ollama"}, {"base_url", fake.base_url()}, {"model", "qwen3:8b"},
                                                        {"connect_timeout_s", 2}, {"total_timeout_s", 20}}}}}}}
                    .dump());
  const std::string identify = "identify " + (d / "objects" / "calibration_sphere" / "capture.bin").string() + " --cfg " +
                               (d / "radar.cfg").string() + " --background " + (d / "background.bin").string() +
                               " --no-rag --json";
  auto r = run_cli(identify + " --llm-config " + config);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out)["identification"];
  EXPECT_EQ(j["backend"], "ollama");
  EXPECT_EQ(j["model"], "qwen3:8b");
  EXPECT_EQ(j["material"], "aluminium");
  const auto chats = fake.requests_to("/api/chat").size();
  EXPECT_GE(chats, 2u);  // reasoning pass + answer pass

  // The same through $LLMATERIAL_CONFIG, with --llm builtin overriding the backend: no LLM call.
  ::setenv("LLMATERIAL_CONFIG", config.c_str(), 1);
  r = run_cli(identify + " --llm builtin");
  ::unsetenv("LLMATERIAL_CONFIG");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["identification"]["backend"], "builtin");
  EXPECT_EQ(fake.requests_to("/api/chat").size(), chats);

  write(config, R"({"llm": {"backend": "ollama", "endpoints": [{"kind": "ollama", "base_url": "http://127.0.0.1:9", "modle": "x"}]}})");
  expect_one_clear_line(run_cli(identify + " --llm-config " + config), "modle");
  write(config, R"({"llm": {"backend": "gpt"}})");
  expect_one_clear_line(run_cli(identify + " --llm-config " + config), "llm.backend 'gpt'");
  expect_one_clear_line(run_cli(identify + " --llm-config " + (d / "missing.json").string()), "missing.json");
  write(config, "[1, 2]");
  expect_one_clear_line(run_cli(identify + " --llm-config " + config), "not a JSON object");
  write(config, R"({"llm": {}, "server": {}})");
  expect_one_clear_line(run_cli(identify + " --llm-config " + config), "unknown key 'server'");
  write(config, R"({"llm": "ollama"})");
  expect_one_clear_line(run_cli(identify + " --llm-config " + config), "\"llm\" must be an object");
  write(config, R"({"llm": {"backend": 3}})");
  expect_one_clear_line(run_cli(identify + " --llm-config " + config), "llm.backend must be builtin, ollama or openai");
}

TEST(Cli, KnowledgeBaseCommands) {
  const fs::path d = workdir() / "kbcli";
  fs::create_directories(d);
  const std::string kb = " --kb " + (d / "kb.sqlite").string();
  write(d / "zta.md", "# ZTA\n\nZirconia-toughened alumina has a relative permittivity of about 14.\n");
  write(d / "garbage.bin", std::string("\x00\x01\x02\xff\xfe", 5));
  // One bad file among good ones: reported (exit 2), the good one is stored all the same.
  auto r = run_cli("kb add " + (d / "garbage.bin").string() + " " + (d / "zta.md").string() + kb);
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("garbage.bin"), std::string::npos) << r.err;
  r = run_cli("kb list --json" + kb);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto docs = nlohmann::json::parse(r.out);
  bool has_zta = false;
  for (const auto& doc : docs) has_zta |= doc["name"] == "zta.md";
  EXPECT_TRUE(has_zta) << r.out;
  // Adding it again is a no-op.
  r = run_cli("kb add " + (d / "zta.md").string() + kb);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  // Search with a measured Fresnel coefficient: the upload is the fact index's first match (ε 14 → Γ 0.578).
  r = run_cli("kb search 'strong reflection ceramic' --fresnel 0.578 --fresnel-sigma 0.02 --json" + kb);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  bool first_fact = false;
  for (const auto& h : nlohmann::json::parse(r.out))
    first_fact |= h["document"] == "zta.md" && h["fact_rank"] == 1;
  EXPECT_TRUE(first_fact) << r.out;
  expect_one_clear_line(run_cli("kb search x --fresnel 1.5" + kb), "fresnel");
  r = run_cli("kb remove zta.md" + kb);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = run_cli("kb search 'zirconia toughened alumina' --json" + kb);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find("zta.md"), std::string::npos) << r.out;
}

TEST(Cli, OpenAiEmbedderWithoutAModelUsesTheServedOne) {
  // The store records the embedding model's name: without --embed-model it is the model the
  // server lists, and a server that lists none is one clear error that loses nothing.
  llmaterial::test::fake_openai fake;
  fake.set_models({"nomic-embed-text-v1.5"});
  fake.set_route_by_model(true);
  const fs::path d = workdir() / "openai-embed";
  fs::create_directories(d);
  write(d / "note.md", "# Note\n\nPTFE has a relative permittivity of about 2.05.\n");
  const std::string kb = " --kb " + (d / "kb.sqlite").string() + " --no-builtin-docs --embedder openai --openai-url " +
                         fake.base_url();
  auto r = run_cli("kb add " + (d / "note.md").string() + kb);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const auto& q : fake.requests_to("/v1/embeddings")) EXPECT_EQ(q.json["model"], "nomic-embed-text-v1.5");
  EXPECT_FALSE(fake.requests_to("/v1/embeddings").empty());
  fake.set_models({});
  expect_one_clear_line(run_cli("kb list" + kb), "lists no model");
}

// Options that used to be silently ignored or coerced (issue 11 #9): each is now a usage error
// naming the option, before anything is read or written.
TEST(Cli, NanZeroEmptyAndOrphanOptionsAreUsageErrors) {
  const std::string any_capture = (workdir() / "nan-options.bin").string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"simulate --preset paper --out " + (workdir() / "sim0").string() + " --frames 0", "--frames"},
      {"simulate --preset paper --out " + (workdir() / "simnan").string() + " --noise-std nan", "--noise-std: must be a finite number"},
      {"kb search --fresnel nan glass", "--fresnel: must be a finite number"},
      {"analyze " + any_capture + " --cfg " + paper_cfg + " --target-angle-deg 5", "--target-angle-deg requires --target-range-m"},
      {"analyze " + any_capture + " --cfg " + paper_cfg + " --target-range-m nan", "--target-range-m: must be a finite number"},
      {"analyze " + any_capture + " --cfg " + paper_cfg + " --max-angle-deg nan", "--max-angle-deg: must be a finite number"},
      {"analyze " + any_capture + " --cfg " + paper_cfg + " --geometry ''", "--geometry: must not be empty"},
      {"kb list --kb ''", "--kb: must not be empty"},
  };
  for (const auto& [args, says] : cases) {
    SCOPED_TRACE(args);
    expect_one_clear_line(run_cli(args), says);
  }
  EXPECT_FALSE(fs::exists(workdir() / "sim0"));
  EXPECT_FALSE(fs::exists(workdir() / "simnan"));
}
