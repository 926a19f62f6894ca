// The radar's serial CLI: the reply parser on byte strings cut at every position, and radar_cli
// against radar_emulator on real pseudo-terminals — a whole cfg, every kind of answer, line-end
// styles with and without echo, a boot banner, and the faults (silence, a vanished port).
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "llmaterial/ingest/radar_cli.hpp"
#include "llmaterial/ingest/radar_emulator.hpp"

using namespace llmaterial::ingest;
using llmaterial::pipeline::error_kind;
using namespace std::chrono_literals;
namespace fs = std::filesystem;

namespace {

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string paper_cfg() { return read_text(fs::path(LLMATERIAL_SOURCE_DIR) / "config/iwr6843isk_paper.cfg"); }

// The commands of a cfg as send_config must send them: no blanks, no comments, no sensorStart.
std::vector<std::string> commands_of(const std::string& cfg) {
  std::vector<std::string> out;
  std::istringstream in(cfg);
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '%' || line.rfind("sensorStart", 0) == 0) continue;
    out.push_back(line);
  }
  return out;
}

std::unique_ptr<radar_emulator> start_emulator(radar_emulator_options o = {}) {
  auto e = radar_emulator::start(std::move(o));
  if (!e) throw std::runtime_error(e.error().text());
  return std::move(*e);
}

radar_cli_options fast_options(const std::string& device) {
  radar_cli_options o;
  o.device = device;
  o.command_timeout = 300ms;
  o.prompt_timeout = 500ms;
  o.settle_time = 20ms;
  return o;
}

radar_cli open_cli(const std::string& device, radar_cli_options o) {
  o.device = device;
  auto c = radar_cli::open(o);
  if (!c) throw std::runtime_error(c.error().text());
  return std::move(*c);
}
radar_cli open_cli(const std::string& device) { return open_cli(device, fast_options(device)); }

double elapsed_ms(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// A firmware answer to `cmd` with `ends` for each line end, optionally echoed.
std::string answer(const std::string& cmd, const std::vector<std::string>& lines, const std::string& ends, bool echo) {
  std::string s = echo ? cmd + ends : std::string();
  for (const auto& l : lines) s += l + ends;
  return s + "mmwDemo:/>";
}

// Feeds `bytes` cut in two at every position, and byte by byte; every way must give `want`.
void expect_parse_everywhere(const std::string& cmd, const std::string& bytes, const cli_reply& want) {
  auto check = [&](const cli_reply_parser& p, const std::string& how) {
    ASSERT_TRUE(p.complete()) << how;
    auto r = p.reply();
    EXPECT_EQ(r.status, want.status) << how;
    EXPECT_EQ(r.lines, want.lines) << how;
    EXPECT_EQ(r.error_code, want.error_code) << how;
    EXPECT_EQ(r.ignored, want.ignored) << how;
    EXPECT_EQ(r.echoed, want.echoed) << how;
    EXPECT_EQ(p.bytes_seen(), bytes.size()) << how;
  };
  for (std::size_t cut = 0; cut <= bytes.size(); ++cut) {
    cli_reply_parser p(cmd);
    std::size_t a = p.feed(std::string_view(bytes).substr(0, cut));
    std::size_t b = p.feed(std::string_view(bytes).substr(cut));
    EXPECT_EQ(a + b, bytes.size());
    check(p, "cut at " + std::to_string(cut));
  }
  cli_reply_parser p(cmd);
  for (char c : bytes) p.feed(std::string_view(&c, 1));
  check(p, "byte by byte");
}

const std::vector<std::string> line_end_styles = {"\n\r", "\r\n", "\r", "\n"};

}  // namespace

// ---------------------------------------------------------------------------------------------
// The parser alone

TEST(CliReplyParser, DoneInEveryLineEndStyleWithAndWithoutEcho) {
  const std::string cmd = "profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 158";
  for (const auto& ends : line_end_styles)
    for (bool echo : {true, false}) {
      SCOPED_TRACE(testing::Message() << "echo " << echo << " ends " << testing::PrintToString(ends));
      cli_reply want;
      want.status = reply_status::done;
      want.lines = {"Done"};
      want.echoed = echo;
      expect_parse_everywhere(cmd, answer(cmd, {"Done"}, ends, echo), want);
    }
}

TEST(CliReplyParser, ErrorWithItsExplanationSplitAnywhere) {
  const std::string cmd = "chirpCfg 0 0 0 0 0 0 0";
  cli_reply want;
  want.status = reply_status::error;
  want.error_code = -1;
  want.echoed = true;
  want.lines = {"Error: Invalid usage of the CLI command", "Error -1"};
  // Blank lines between, a doubled line end and a trailing space are noise.
  std::string bytes = cmd + "\n\r\n\rError: Invalid usage of the CLI command \r\n\nError -1\n\rmmwDemo:/>";
  expect_parse_everywhere(cmd, bytes, want);

  cli_reply_parser p(cmd);
  p.feed(bytes);
  EXPECT_EQ(describe_reply(p.reply()),
            "the radar answered `Error -1` to `chirpCfg 0 0 0 0 0 0 0`: Error: Invalid usage of the CLI command");
}

TEST(CliReplyParser, NotRecognizedSkippedIgnoredAndAnEmptyLine) {
  {
    cli_reply want;
    want.status = reply_status::not_recognized;
    want.echoed = true;
    want.lines = {"'fooCfg' is not recognized as a CLI command"};
    expect_parse_everywhere("fooCfg 1", answer("fooCfg 1", want.lines, "\n\r", true), want);
  }
  {
    cli_reply want;
    want.status = reply_status::skipped;
    want.lines = {"Skipped"};
    expect_parse_everywhere("% note", answer("% note", want.lines, "\r\n", false), want);
  }
  {
    cli_reply want;
    want.status = reply_status::done;
    want.ignored = true;
    want.echoed = true;
    want.lines = {"Ignored: Sensor is already stopped", "Done"};
    expect_parse_everywhere("sensorStop", answer("sensorStop", want.lines, "\r", true), want);
  }
  {
    cli_reply want;  // a prompt alone: neither Done nor Error
    expect_parse_everywhere("", "\n\rmmwDemo:/>", want);
  }
}

TEST(CliReplyParser, BannerLinesAreKeptAndTheEchoIsOnlyTheFirstLine) {
  // An echo must come first; the same text later is the radar's output, not the echo.
  const std::string bytes =
      "\n\r******\n\rxWR68xx MMW Demo 03.05.00.04\n\r******\n\rversion\n\rDone\n\rmmwDemo:/>";
  cli_reply_parser p("version");
  p.feed(bytes);
  ASSERT_TRUE(p.complete());
  auto r = p.reply();
  EXPECT_FALSE(r.echoed);
  EXPECT_EQ(r.lines, (std::vector<std::string>{"******", "xWR68xx MMW Demo 03.05.00.04", "******", "version", "Done"}));
  EXPECT_EQ(r.status, reply_status::done);
}

TEST(CliReplyParser, StopsAtThePromptAndAnErrorLineWinsOverDone) {
  cli_reply_parser p("sensorStart");
  const std::string bytes = "sensorStart\n\rError: LVDS stream failed\n\rDone\n\rmmwDemo:/>left over";
  EXPECT_EQ(p.feed(bytes), bytes.size() - std::string("left over").size());
  ASSERT_TRUE(p.complete());
  EXPECT_EQ(p.feed("more"), 0u);
  auto r = p.reply();
  EXPECT_EQ(r.status, reply_status::error);
  EXPECT_EQ(r.error_code, 0);
  EXPECT_EQ(describe_reply(r), "the radar answered `Error: LVDS stream failed` to `sensorStart`: Done");
}

TEST(CliReplyParser, IncompleteUntilThePromptArrives) {
  cli_reply_parser p("flushCfg");
  p.feed("flushCfg\n\rDone\n\rmmwDemo:/");
  EXPECT_FALSE(p.complete());
  EXPECT_EQ(p.reply().status, reply_status::done);  // so far
  p.feed(">");
  EXPECT_TRUE(p.complete());
}

// ---------------------------------------------------------------------------------------------
// radar_cli against the emulator

TEST(RadarCli, SendsThePaperCfgWithoutCommentsAndLeavesSensorStartToTheCaller) {
  radar_emulator_options eo;
  eo.require_demo_config = true;  // every command the xwr68xx demo checks must arrive
  auto emu = start_emulator(eo);
  auto cli = open_cli(emu->device());
  const std::string cfg = paper_cfg();
  auto sent = cli.send_config(cfg, "iwr6843isk_paper.cfg");
  ASSERT_TRUE(sent) << sent.error().text();
  EXPECT_EQ(emu->received(), commands_of(cfg));
  EXPECT_FALSE(emu->sensor_running());
  for (const auto& l : emu->received()) EXPECT_NE(l[0], '%') << l;

  auto started = cli.sensor_start();
  ASSERT_TRUE(started) << started.error().text();
  EXPECT_TRUE(emu->sensor_running());
  EXPECT_EQ(emu->received().back(), "sensorStart");
  EXPECT_EQ(emu->received().size(), commands_of(cfg).size() + 1);
}

TEST(RadarCli, SendsTheRealCapturesCfgs) {
  for (const char* name : {"mmrobot_iwr1443.cfg", "uw_awr16xx.cfg"}) {
    SCOPED_TRACE(name);
    auto emu = start_emulator();
    auto cli = open_cli(emu->device());
    std::string cfg = read_text(fs::path(LLMATERIAL_SHARED_DIR) / "data/real" / name);
    auto sent = cli.send_config(cfg, name);
    ASSERT_TRUE(sent) << sent.error().text();
    EXPECT_EQ(emu->received(), commands_of(cfg));
    ASSERT_TRUE(cli.sensor_start());
    EXPECT_TRUE(emu->sensor_running());
  }
}

TEST(RadarCli, AnErrorNamesTheCfgLineQuotesTheAnswerAndStopsThere) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  std::string cfg = paper_cfg();
  // Line 12 (after the two comments) loses its last word: the firmware's argument count check.
  const std::string good = "chirpCfg 1 1 0 0 0 0 0 4\n";
  auto at = cfg.find(good);
  ASSERT_NE(at, std::string::npos);
  cfg.replace(at, good.size(), "chirpCfg 1 1 0 0 0 0 0\n");
  auto sent = cli.send_config(cfg, "radar.cfg");
  ASSERT_FALSE(sent);
  EXPECT_EQ(sent.error().kind, error_kind::device);
  EXPECT_EQ(sent.error().where, "radar.cfg:12");
  EXPECT_EQ(sent.error().text(),
            "radar.cfg:12: the radar answered `Error -1` to `chirpCfg 1 1 0 0 0 0 0`: Error: Invalid usage of the CLI "
            "command");
  EXPECT_EQ(emu->received().back(), "chirpCfg 1 1 0 0 0 0 0");  // nothing after the failure was sent
}

TEST(RadarCli, AnInjectedErrorCodeIsQuoted) {
  auto emu = start_emulator();
  emu->fail_command("frameCfg", -2, "frame periodicity is shorter than the chirps");
  auto cli = open_cli(emu->device());
  auto sent = cli.send_config(paper_cfg(), "iwr6843isk_paper.cfg");
  ASSERT_FALSE(sent);
  EXPECT_EQ(sent.error().where, "iwr6843isk_paper.cfg:14");
  EXPECT_EQ(sent.error().message,
            "the radar answered `Error -2` to `frameCfg 0 2 32 0 100 1 0`: Error: frame periodicity is shorter than "
            "the chirps");
}

TEST(RadarCli, AnUnknownCommandIsReportedWithItsLine) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  auto sent = cli.send_config("sensorStop\n\n% comment\nantGeometry0 0 -1 -2 -3\nflushCfg\n", "aop.cfg");
  ASSERT_FALSE(sent);
  EXPECT_EQ(sent.error().kind, error_kind::device);
  EXPECT_EQ(sent.error().where, "aop.cfg:4");
  EXPECT_NE(sent.error().message.find("`'antGeometry0' is not recognized as a CLI command` to `antGeometry0 0 -1 -2 -3`"),
            std::string::npos)
      << sent.error().message;
  EXPECT_EQ(emu->received(), (std::vector<std::string>{"sensorStop", "antGeometry0 0 -1 -2 -3"}));
}

TEST(RadarCli, ACommentSentByHandIsSkipped) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  auto r = cli.command("% hello");
  ASSERT_TRUE(r) << r.error().text();
  EXPECT_EQ(r->status, reply_status::skipped);
  EXPECT_TRUE(r->echoed);
}

TEST(RadarCli, IgnoredAnswersWhileRunning) {
  std::atomic<int> starts{0}, stops{0};
  radar_emulator_options eo;
  eo.on_sensor_start = [&] { ++starts; };
  eo.on_sensor_stop = [&] { ++stops; };
  auto emu = start_emulator(eo);
  auto cli = open_cli(emu->device());
  ASSERT_TRUE(cli.send_config(paper_cfg(), "p.cfg"));
  ASSERT_TRUE(cli.sensor_start());
  // sensorStart twice: the firmware says Ignored + Done; the sensor is where the caller wants it.
  auto again = cli.command("sensorStart");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, reply_status::done);
  EXPECT_TRUE(again->ignored);
  ASSERT_TRUE(cli.sensor_start());
  EXPECT_EQ(starts.load(), 1);
  EXPECT_EQ(emu->sensor_starts(), 1);
  // Configuration while running is not applied: send_config must say so, not carry on.
  auto sent = cli.send_config("% no sensorStop first\nchannelCfg 15 7 0\n", "running.cfg");
  ASSERT_FALSE(sent);
  EXPECT_EQ(sent.error().text(),
            "running.cfg:2: the radar did not apply `channelCfg 15 7 0`: it answered `Ignored: This command is not "
            "allowed after sensor has started` — the sensor is running: send sensorStop first");
  ASSERT_TRUE(cli.sensor_stop());
  EXPECT_EQ(stops.load(), 1);
  auto stop_again = cli.command("sensorStop");
  ASSERT_TRUE(stop_again);
  EXPECT_TRUE(stop_again->ignored);
  ASSERT_TRUE(cli.sensor_stop());  // already stopped is fine
  EXPECT_EQ(stops.load(), 1);
  // And a cfg that begins with sensorStop (Ignored: already stopped) goes through.
  ASSERT_TRUE(cli.send_config(paper_cfg(), "p.cfg"));
}

TEST(RadarCli, SensorStartAndStopFireTheEmulatorsCallbacksBeforeDone) {
  std::atomic<int> starts{0}, stops{0};
  radar_emulator_options eo;
  eo.on_sensor_start = [&] { ++starts; };
  eo.on_sensor_stop = [&] { ++stops; };
  auto emu = start_emulator(eo);
  auto cli = open_cli(emu->device());
  ASSERT_TRUE(cli.send_config(paper_cfg(), "p.cfg"));
  EXPECT_EQ(starts.load(), 0);
  ASSERT_TRUE(cli.sensor_start());
  EXPECT_EQ(starts.load(), 1);  // no wait: the callback ran before the radar wrote Done
  EXPECT_EQ(stops.load(), 0);
  ASSERT_TRUE(cli.sensor_stop());
  EXPECT_EQ(stops.load(), 1);
  ASSERT_TRUE(cli.sensor_start());
  EXPECT_EQ(starts.load(), 2);
}

TEST(RadarCli, SensorStartWithoutConfigurationQuotesTheFirmware) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  auto r = cli.sensor_start();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::device);
  EXPECT_EQ(r.error().message.rfind("the radar answered `Error -1` to `sensorStart`: Error: Full configuration must "
                                    "be provided before sensor can be started the first time",
                                    0),
            0u)
      << r.error().message;
  EXPECT_FALSE(emu->sensor_running());
}

TEST(RadarCli, EveryLineEndStyleWithAndWithoutEcho) {
  for (const auto& ends : line_end_styles)
    for (bool echo : {true, false}) {
      SCOPED_TRACE(testing::Message() << "echo " << echo << " ends " << testing::PrintToString(ends));
      radar_emulator_options eo;
      eo.echo = echo;
      eo.line_end = ends;
      auto emu = start_emulator(eo);
      auto cli = open_cli(emu->device());
      auto v = cli.command("version");
      ASSERT_TRUE(v) << v.error().text();
      EXPECT_EQ(v->echoed, echo);
      EXPECT_EQ(v->status, reply_status::done);
      EXPECT_EQ(v->lines.front(), "Platform                : xWR68xx");
      auto bad = cli.command("profileCfg 0 60");
      ASSERT_TRUE(bad);
      EXPECT_EQ(bad->status, reply_status::error);
      EXPECT_EQ(bad->error_code, -1);
      ASSERT_TRUE(cli.send_config(paper_cfg(), "p.cfg"));
      ASSERT_TRUE(cli.sensor_start());
    }
}

TEST(RadarCli, ABoardBootingAsWeConnectIsNotMistakenForAnAnswer) {
  // Banner + prompt, then the prompt answering open()'s empty line: the second prompt must not be
  // taken as the (empty) answer to the first command.
  radar_emulator_options eo;
  eo.boot_on_first_input = true;
  auto emu = start_emulator(eo);
  auto cli = open_cli(emu->device());
  auto v = cli.command("version");
  ASSERT_TRUE(v) << v.error().text();
  EXPECT_TRUE(v->echoed);
  EXPECT_EQ(v->status, reply_status::done);
  EXPECT_EQ(v->lines.front(), "Platform                : xWR68xx");
}

TEST(RadarCli, WhitespaceAndCrlfInTheCfgAreNormalised) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  auto sent = cli.send_config("sensorStop\r\n  flushCfg \r\nadcCfg\t2   1\r\n\r\n", "win.cfg");
  ASSERT_TRUE(sent) << sent.error().text();
  EXPECT_EQ(emu->received(), (std::vector<std::string>{"sensorStop", "flushCfg", "adcCfg 2 1"}));
}

TEST(RadarCli, OverlongLinesAreRefusedBeforeSending) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  std::string longline = "compRangeBiasAndRxChanPhase 0.0";
  while (longline.size() <= max_cli_line) longline += " 0.123456";
  auto r = cli.command(longline);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_argument);
  auto sent = cli.send_config("sensorStop\n" + longline + "\n", "long.cfg");
  ASSERT_FALSE(sent);
  EXPECT_EQ(sent.error().kind, error_kind::invalid_config);
  EXPECT_EQ(sent.error().where, "long.cfg:2");
  EXPECT_EQ(emu->received(), (std::vector<std::string>{"sensorStop"}));
}

TEST(RadarCli, ARadarThatStopsAnsweringTimesOutWithinTheBound) {
  auto emu = start_emulator();
  emu->go_silent("profileCfg");
  auto o = fast_options(emu->device());
  auto cli = open_cli(emu->device(), o);
  auto t0 = std::chrono::steady_clock::now();
  auto sent = cli.send_config(paper_cfg(), "iwr6843isk_paper.cfg");
  double ms = elapsed_ms(t0);
  ASSERT_FALSE(sent);
  EXPECT_EQ(sent.error().kind, error_kind::device);
  EXPECT_EQ(sent.error().where, "iwr6843isk_paper.cfg:10");
  EXPECT_EQ(sent.error().message.rfind("no prompt from the radar on " + emu->device() +
                                           " within 300 ms after `profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 158`",
                                       0),
            0u)
      << sent.error().message;
  EXPECT_NE(sent.error().message.find("stopped answering"), std::string::npos);
  EXPECT_GE(ms, 300);
  EXPECT_LT(ms, 300 + 400);
  // Still silent: the next command times out as well, and no sooner.
  t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(cli.command("version"));
  EXPECT_GE(elapsed_ms(t0), 300);
}

TEST(RadarCli, NoPromptAtOpenAsksWhetherThisIsTheCliPort) {
  auto emu = start_emulator();
  emu->go_silent();
  auto o = fast_options(emu->device());
  auto t0 = std::chrono::steady_clock::now();
  auto c = radar_cli::open(o);
  double ms = elapsed_ms(t0);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().kind, error_kind::device);
  EXPECT_NE(c.error().message.find("no prompt from the radar on " + emu->device() + " within 500 ms"), std::string::npos)
      << c.error().message;
  EXPECT_NE(c.error().message.find("is this the CLI (Enhanced/Application) port"), std::string::npos);
  EXPECT_GE(ms, 500);
  EXPECT_LT(ms, 500 + 400);
}

TEST(RadarCli, ThePortVanishingMidConfigIsReportedAtOnce) {
  auto emu = start_emulator();
  emu->disappear("frameCfg");
  auto o = fast_options(emu->device());
  o.command_timeout = 2000ms;  // the report must not wait for a timeout
  auto cli = open_cli(emu->device(), o);
  auto t0 = std::chrono::steady_clock::now();
  auto sent = cli.send_config(paper_cfg(), "iwr6843isk_paper.cfg");
  ASSERT_FALSE(sent);
  EXPECT_LT(elapsed_ms(t0), 1000);
  EXPECT_EQ(sent.error().kind, error_kind::device);
  EXPECT_EQ(sent.error().where, "iwr6843isk_paper.cfg:14");
  EXPECT_EQ(sent.error().message.rfind("the serial port " + emu->device() + " went away (", 0), 0u)
      << sent.error().message;
  EXPECT_NE(sent.error().message.find("after `frameCfg 0 2 32 0 100 1 0`"), std::string::npos) << sent.error().message;
  EXPECT_FALSE(cli.is_open());
  auto next = cli.sensor_start();
  ASSERT_FALSE(next);
  EXPECT_NE(next.error().message.find("went away earlier"), std::string::npos) << next.error().message;
}

TEST(RadarCli, ThePortVanishingBetweenCommandsIsReportedAtOnce) {
  auto emu = start_emulator();
  auto o = fast_options(emu->device());
  o.command_timeout = 2000ms;
  auto cli = open_cli(emu->device(), o);
  ASSERT_TRUE(cli.command("version"));
  emu->disappear();
  auto t0 = std::chrono::steady_clock::now();
  auto r = cli.sensor_stop();
  ASSERT_FALSE(r);
  EXPECT_LT(elapsed_ms(t0), 1000);
  EXPECT_NE(r.error().message.find("went away"), std::string::npos) << r.error().message;
  // Opening it again fails cleanly too: the pty is gone.
  auto again = radar_cli::open(o);
  ASSERT_FALSE(again);
  EXPECT_EQ(again.error().kind, error_kind::device);
}

TEST(RadarCli, OpenErrorsSayWhatToDo) {
  auto missing = radar_cli::open(fast_options("/dev/ttyACM-llmaterial-missing"));
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().kind, error_kind::device);
  EXPECT_NE(missing.error().message.find("/dev/ttyACM-llmaterial-missing"), std::string::npos);
  EXPECT_NE(missing.error().message.find("is the board plugged in?"), std::string::npos) << missing.error().message;

  auto not_a_tty = radar_cli::open(fast_options("/dev/null"));
  ASSERT_FALSE(not_a_tty);
  EXPECT_EQ(not_a_tty.error().kind, error_kind::device);
  EXPECT_NE(not_a_tty.error().message.find("/dev/null"), std::string::npos) << not_a_tty.error().message;

  EXPECT_EQ(radar_cli::open(radar_cli_options{}).error().kind, error_kind::invalid_argument);
}

TEST(RadarCli, ClosedSessionsFailCleanly) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  cli.close();
  cli.close();
  EXPECT_FALSE(cli.is_open());
  auto r = cli.command("version");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::device);
  radar_cli moved = open_cli(emu->device());
  radar_cli taker = std::move(moved);
  EXPECT_TRUE(taker.command("version"));
}

TEST(RadarEmulator, SymlinkPointsAtThePtyAndGoesAwayWithIt) {
  std::string link = (fs::temp_directory_path() / ("llmaterial-radar-test-" + std::to_string(::getpid()))).string();
  fs::remove(link);
  {
    radar_emulator_options eo;
    eo.link_path = link;
    auto emu = start_emulator(eo);
    ASSERT_TRUE(fs::is_symlink(link));
    EXPECT_EQ(fs::read_symlink(link).string(), emu->device());
    EXPECT_EQ(emu->device().rfind("/dev/pts/", 0), 0u) << emu->device();
    auto cli = open_cli(link);
    EXPECT_TRUE(cli.command("version"));
  }
  EXPECT_FALSE(fs::exists(fs::symlink_status(link)));
  // A regular file at the link path is not clobbered.
  { std::ofstream(link) << "keep"; }
  radar_emulator_options eo;
  eo.link_path = link;
  auto e = radar_emulator::start(eo);
  EXPECT_FALSE(e);
  EXPECT_EQ(read_text(link), "keep");
  fs::remove(link);
}

TEST(RadarCli, ALateAnswerAfterATimeoutIsNotTakenForTheNextCommandsAnswer) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());  // command_timeout 300 ms
  emu->delay_answers(450ms);
  auto slow = cli.command("version");
  ASSERT_FALSE(slow);
  EXPECT_NE(slow.error().message.find("no prompt from the radar"), std::string::npos) << slow.error().message;
  emu->resume();
  // The version answer arrives ~150 ms into this call; it must be skipped, not returned.
  auto r = cli.command("queryDemoStatus");
  ASSERT_TRUE(r) << r.error().text();
  EXPECT_TRUE(r->echoed);
  EXPECT_EQ(r->status, reply_status::done);
  EXPECT_EQ(r->lines, (std::vector<std::string>{"Sensor State: 0", "Data port baud rate: 921600", "Done"}));
}

TEST(RadarCli, ARadarThatAnswersAgainAfterATimeoutIsUsable) {
  auto emu = start_emulator();
  auto cli = open_cli(emu->device());
  emu->go_silent();
  ASSERT_FALSE(cli.command("version"));
  emu->resume();
  auto r = cli.command("version");
  ASSERT_TRUE(r) << r.error().text();
  EXPECT_EQ(r->status, reply_status::done);
  EXPECT_TRUE(r->echoed);
}
