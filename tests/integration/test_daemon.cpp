// The real daemon on 127.0.0.1:<ephemeral>, driven over real sockets: HTTP with llm::http_fetch
// (a Beast client), raw TCP for malformed and slow clients, and a Beast WebSocket client.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <sys/time.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "daemon_fixture.hpp"
#include "fake_ollama.hpp"
#include "llm_fixtures.hpp"
#include "llmaterial/daemon/server.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/sim/demo_dataset.hpp"

namespace fs = std::filesystem;
namespace net = boost::asio;
namespace beast = boost::beast;
using nlohmann::json;
using namespace llmaterial;

namespace {

using namespace llmaterial_test;

TEST_F(Daemon, HealthzReportsTheShippedKnowledgeBase) {
  auto r = call("GET", "/healthz");
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.body["status"], "ok");
  EXPECT_EQ(r.body["version"], LLMATERIAL_VERSION);
  EXPECT_GE(r.body["documents"].get<int>(), 10);
  EXPECT_GT(r.body["chunks"].get<int>(), 50);
  EXPECT_TRUE(r.body["active_calibration"].is_null());
  EXPECT_EQ(r.body["llm"]["backend"], "builtin");
  EXPECT_TRUE(r.body["llm"]["model"].is_null());
}

TEST_F(Daemon, IdentifyMatchesTheCliForTheSameInputs) {
  // Calibrate over HTTP with the dataset's sphere, make it active, identify the glass bottle.
  form cal;
  cal.file("capture", "sphere.bin", read_file(demo().dir.path / "calibration" / "sphere.bin"))
      .file("background", "background.bin", demo().background)
      .field("sphere_diameter_m", "0.063");
  auto c = post_form("/calibrations", cal);
  ASSERT_EQ(c.status, 201) << c.raw;
  EXPECT_NEAR(c.body["k_m2"].get<double>(), demo().demo.calibration.k_m2, 1e-9 * demo().demo.calibration.k_m2);
  auto act = call("PUT", "/calibrations/active", json{{"id", c.body["id"]}}.dump());
  ASSERT_EQ(act.status, 200) << act.raw;

  auto r = post_form("/identify", identify_form("glass_bottle"));
  ASSERT_EQ(r.status, 200) << r.raw;

  // The same with the CLI.
  const auto& o = demo().object("glass_bottle");
  const fs::path out = data.path / "cli.json";
  const std::string cmd = std::string(LLMATERIAL_CLI) + " identify " + (demo().dir.path / o.capture).string() + " --cfg " +
                          demo().demo.cfg_path.string() + " --calibration " + demo().demo.calibration_path.string() +
                          " --background " + demo().demo.background_path.string() + " --geometry " +
                          (demo().dir.path / o.geometry).string() + " --kb " + (data.path / "cli-kb.sqlite").string() +
                          " --json > " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const json cli = json::parse(read_file(out));
  for (const char* key : {"range_m", "angle_deg", "snr_db", "rcs_m2", "fresnel_coefficient", "relative_permittivity"}) {
    ASSERT_TRUE(r.body["parameters"][key].is_number()) << key;
    EXPECT_DOUBLE_EQ(r.body["parameters"][key].get<double>(), cli["parameters"][key].get<double>()) << key;
  }
  EXPECT_EQ(r.body["identification"]["material"], cli["identification"]["material"]);
  EXPECT_EQ(r.body["identification"]["category"], cli["identification"]["category"]);
  EXPECT_EQ(r.body["identification"]["confidence"], cli["identification"]["confidence"]);
  EXPECT_EQ(r.body["flags"]["calibrated"], true);
  // The extras of the API: id, timings per stage, input hashes; the history keeps it.
  ASSERT_TRUE(r.body["id"].is_number_integer());
  for (const char* stage : {"decode", "dsp", "em", "retrieval", "reasoning", "total"}) EXPECT_TRUE(r.body["timings_ms"][stage].is_number()) << stage;
  EXPECT_EQ(r.body["input_hashes"]["capture"].get<std::string>().size(), 64u);
  auto h = call("GET", "/identifications/" + std::to_string(r.body["id"].get<long long>()));
  ASSERT_EQ(h.status, 200) << h.raw;
  EXPECT_EQ(h.body["material"], r.body["identification"]["material"]);
  EXPECT_EQ(h.body["result"]["parameters"], r.body["parameters"]);
}

TEST_F(Daemon, HistoryAndActiveCalibrationSurviveARestart) {
  auto imported = srv->import_calibration(demo().demo.calibration, "demo sphere", true);
  ASSERT_TRUE(imported) << imported.error().text();
  auto r = post_form("/analyze", identify_form("metal_bottle"));
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_TRUE(r.body["flags"]["conductor_like"].get<bool>());
  srv->stop();
  srv.reset();
  start();
  auto list = call("GET", "/identifications?limit=10");
  ASSERT_EQ(list.status, 200) << list.raw;
  EXPECT_EQ(list.body["total"], 1);
  ASSERT_EQ(list.body["identifications"].size(), 1u);
  EXPECT_EQ(list.body["identifications"][0]["kind"], "analyze");
  auto cals = call("GET", "/calibrations");
  EXPECT_EQ(cals.body["active"], *imported);
}

TEST_F(Daemon, CalibrationOfAnotherRadarConfigIsAConflict) {
  dsp::calibration other = demo().demo.calibration;
  other.fingerprint = "0000000000000000";
  auto id = srv->import_calibration(other, "another radar", false);
  ASSERT_TRUE(id);
  form f = identify_form("glass_cup");
  f.field("calibration", std::to_string(*id));
  auto r = post_form("/identify", f);
  EXPECT_EQ(r.status, 409) << r.raw;
  EXPECT_EQ(r.body["error"]["type"], "mismatch");
  form g = identify_form("glass_cup");
  g.field("calibration", "999");
  auto missing = post_form("/identify", g);
  EXPECT_EQ(missing.status, 404) << missing.raw;
}

TEST_F(Daemon, BadRequestsGetClearErrorsAndTheDaemonKeepsServing) {
  form no_capture;
  no_capture.field("geometry", "{}");
  auto a = post_form("/identify", no_capture);
  EXPECT_EQ(a.status, 400);
  EXPECT_EQ(a.body["error"]["type"], "invalid_argument");
  EXPECT_NE(a.body["error"]["message"].get<std::string>().find("capture"), std::string::npos) << a.raw;

  form bad_options = identify_form("glass_cup");
  bad_options.field("options", "{not json");
  auto b = post_form("/identify", bad_options);
  EXPECT_EQ(b.status, 400);
  EXPECT_NE(b.body["error"]["message"].get<std::string>().find("options"), std::string::npos) << b.raw;

  form unknown_option = identify_form("glass_cup");
  unknown_option.field("options", R"({"frobnicate": 1})");
  EXPECT_EQ(post_form("/identify", unknown_option).status, 400);

  form bad_geometry = identify_form("glass_cup", false);
  bad_geometry.field("geometry", R"({"shape": "cylinder", "radius_m": -1, "height_m": 0.1})");
  auto bg = post_form("/identify", bad_geometry);
  EXPECT_EQ(bg.status, 400) << bg.raw;
  EXPECT_NE(bg.raw.find("geometry"), std::string::npos) << bg.raw;

  form twice = identify_form("glass_cup");
  twice.field("geometry", demo().geometry("glass_cup"));
  auto tw = post_form("/identify", twice);
  EXPECT_EQ(tw.status, 400) << tw.raw;
  EXPECT_NE(tw.raw.find("more than once"), std::string::npos) << tw.raw;

  form garbage;
  garbage.file("capture", "x.bin", std::string(1000, 'x'));
  auto g = post_form("/analyze", garbage);
  EXPECT_EQ(g.status, 422) << g.raw;
  EXPECT_EQ(g.body["error"]["type"], "invalid_capture");

  const std::string truncated = identify_form("glass_cup").body.substr(0, 5000);
  auto t = call("POST", "/identify", truncated, identify_form("glass_cup").content_type());
  EXPECT_EQ(t.status, 400) << t.raw;

  EXPECT_EQ(call("POST", "/identify", "{}", "application/json").status, 400);
  EXPECT_EQ(call("GET", "/nope").status, 404);
  auto m = call("DELETE", "/identify");
  EXPECT_EQ(m.status, 405);
  EXPECT_EQ(m.header("Allow"), "POST");
  EXPECT_EQ(call("GET", "/jobs/nope").status, 404);
  EXPECT_EQ(call("GET", "/identifications?limit=abc").status, 400);

  // Malformed HTTP on a raw socket: a 400 in words, and the next client is served.
  const std::string junk = raw_exchange("THIS IS NOT HTTP\r\n\r\n");
  EXPECT_NE(junk.find("400"), std::string::npos) << junk;
  const std::string traversal = raw_exchange("GET /../../../etc/passwd HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_NE(traversal.find("404"), std::string::npos) << traversal;
  EXPECT_EQ(traversal.find("root:"), std::string::npos);
  EXPECT_EQ(call("GET", "/healthz").status, 200);
}

TEST_F(Daemon, BodyOverTheLimitIs413) {
  srv->stop();
  srv.reset();
  start([](daemon::daemon_settings& s) { s.body_limit_bytes = 64 * 1024; });
  // Content-Length over the limit: refused before the body is read, and the client (still
  // sending) gets the answer rather than a reset.
  auto r = post_form("/analyze", identify_form("glass_cup"));
  EXPECT_EQ(r.status, 413) << r.raw;
  EXPECT_EQ(r.body["error"]["type"], "too_large");
  EXPECT_NE(r.raw.find("body_limit_bytes"), std::string::npos);
  // Expect: 100-continue over the limit: the 413 comes instead of the 100.
  const std::string expect = raw_exchange("POST /analyze HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
                                          "Content-Length: 9999999\r\nExpect: 100-continue\r\n\r\n");
  EXPECT_EQ(expect.rfind("HTTP/1.1 413", 0), 0u) << expect;
  // Chunked, no length given: cut off when the body passes the limit.
  const std::string chunk(70 * 1024, 'x');
  std::ostringstream chunked;
  chunked << "POST /analyze HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\nContent-Type: multipart/form-data; boundary=b\r\n\r\n"
          << std::hex << chunk.size() << "\r\n" << chunk << "\r\n0\r\n\r\n";
  const std::string ch = raw_exchange(chunked.str());
  EXPECT_EQ(ch.rfind("HTTP/1.1 413", 0), 0u) << ch.substr(0, 200);
  EXPECT_EQ(call("GET", "/healthz").status, 200);
}

TEST_F(Daemon, SlowClientDoesNotStarveOthers) {
  srv->stop();
  srv.reset();
  start([](daemon::daemon_settings& s) { s.request_timeout_s = 1.5; });
  // A slowloris connection: half a request line, then nothing.
  net::io_context io;
  net::ip::tcp::socket slow(io);
  slow.connect({net::ip::make_address("127.0.0.1"), srv->port()});
  net::write(slow, net::buffer(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ")));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(call("GET", "/healthz").status, 200);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(1));
  // The slow one is cut off after request_timeout_s.
  char buf[256];
  boost::system::error_code ec;
  slow.read_some(net::buffer(buf), ec);
  EXPECT_TRUE(ec) << "the slow connection should be closed";
}

TEST_F(Daemon, KnowledgeDocumentsUploadListSearchDelete) {
  form up;
  up.file("file", "zirconia.md",
          "# Yttria-stabilised zirconia\n\nYttria-stabilised zirconia (YSZ) is a ceramic used for dental crowns. Its relative "
          "permittivity at 60 GHz is about 25 (range 23 to 28), loss tangent 0.001.\n")
      .file("file", "scan.pdf", std::string("%PDF-1.4\n") + std::string(200, '\x01'));
  auto r = post_form("/kb/documents", up);
  ASSERT_EQ(r.status, 201) << r.raw;
  ASSERT_EQ(r.body["documents"].size(), 2u);
  EXPECT_EQ(r.body["documents"][0]["status"], "indexed");
  EXPECT_EQ(r.body["documents"][1]["status"], "failed");  // a broken PDF loses nothing else
  const long long id = r.body["documents"][0]["id"];

  auto list = call("GET", "/kb/documents");
  ASSERT_EQ(list.status, 200);
  bool found = false;
  for (const auto& d : list.body["documents"]) found = found || d["name"] == "zirconia.md";
  EXPECT_TRUE(found);

  auto s = call("GET", "/kb/search?q=zirconia+dental+crowns&k=3");
  ASSERT_EQ(s.status, 200) << s.raw;
  ASSERT_FALSE(s.body["hits"].empty());
  EXPECT_EQ(s.body["hits"][0]["document"], "zirconia.md");
  EXPECT_NE(s.body["hits"][0]["snippet"].get<std::string>().find("**zirconia**"), std::string::npos) << s.body["hits"][0]["snippet"];
  EXPECT_EQ(s.body["hits"][0]["bm25_rank"], 1);
  EXPECT_TRUE(s.body["hits"][0]["page"].is_null()) << "Markdown has no pages";

  // The chunk behind a hit, whole, by id; unknown ids are 404, other methods 405.
  const long long chunk_id = s.body["hits"][0]["chunk_id"].get<long long>();
  auto c = call("GET", "/kb/chunks/" + std::to_string(chunk_id));
  ASSERT_EQ(c.status, 200) << c.raw;
  EXPECT_EQ(c.body["chunk_id"], chunk_id);
  EXPECT_EQ(c.body["document"], "zirconia.md");
  EXPECT_EQ(c.body["text"], s.body["hits"][0]["text"]);
  EXPECT_EQ(c.body["paged"], false);
  EXPECT_TRUE(c.body["pages"].is_array());
  EXPECT_EQ(call("GET", "/kb/chunks/999999").status, 404);
  EXPECT_EQ(call("GET", "/kb/chunks/x1").status, 404);
  EXPECT_EQ(call("DELETE", "/kb/chunks/" + std::to_string(chunk_id)).status, 405);

  auto garbage = post_form("/kb/documents", form().file("file", "noise.bin", std::string("\x00\xff\xfe\x01", 4) + std::string(100, '\0')));
  EXPECT_EQ(garbage.status, 415) << garbage.raw;

  EXPECT_EQ(call("DELETE", "/kb/documents/" + std::to_string(id)).status, 200);
  EXPECT_EQ(call("GET", "/kb/documents/" + std::to_string(id)).status, 404);
  EXPECT_EQ(call("DELETE", "/kb/documents/" + std::to_string(id)).status, 404);
}

TEST_F(Daemon, AsyncIdentifyStreamsJobAndResultOverWebSocket) {
  net::io_context io;
  beast::websocket::stream<net::ip::tcp::socket> ws(io);
  ws.next_layer().connect({net::ip::make_address("127.0.0.1"), srv->port()});
  timeval tv{10, 0};  // a read that waits longer fails the test instead of hanging it
  setsockopt(ws.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ws.handshake("127.0.0.1", "/ws");
  ws.write(net::buffer(std::string(R"({"type": "subscribe", "topics": ["job", "result", "parameters"]})")));

  auto r = post_form("/identify?async=true", identify_form("plastic_bottle"));
  ASSERT_EQ(r.status, 202) << r.raw;
  const std::string job = r.body["job"];

  std::vector<json> got;
  std::uint64_t last_seq = 0;
  bool have_result = false;
  while (!have_result && got.size() < 100) {
    beast::flat_buffer buf;
    ws.read(buf);
    json m = json::parse(beast::buffers_to_string(buf.data()));
    ASSERT_TRUE(m.contains("seq"));
    EXPECT_GT(m["seq"].get<std::uint64_t>(), last_seq);
    last_seq = m["seq"];
    EXPECT_NE(m["type"], "maps");  // not subscribed
    if (m["type"] == "result") have_result = true;
    got.push_back(std::move(m));
  }
  ASSERT_TRUE(have_result);
  bool saw_running = false, saw_parameters = false;
  for (const auto& m : got) {
    if (m["type"] == "job" && m["job"] == job && m["state"] == "running") saw_running = true;
    if (m["type"] == "parameters" && m["job"] == job) saw_parameters = true;
  }
  EXPECT_TRUE(saw_running);
  EXPECT_TRUE(saw_parameters);
  EXPECT_EQ(got.back()["result"]["identification"]["category"].is_string(), true);

  json status;
  for (int i = 0; i < 100; ++i) {
    status = call("GET", "/jobs/" + job).body;
    if (status["state"] == "done") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(status["state"], "done");
  EXPECT_TRUE(status["result"]["identification"].is_object());

  // Garbage on the socket, and a "type" that is not a string: error messages (after any job
  // messages still on their way), the connection and the daemon stay.
  ws.write(net::buffer(std::string(R"({"type": 1})")));
  ws.write(net::buffer(std::string("not json")));
  std::string type;
  for (int i = 0; i < 20 && type != "error"; ++i) {
    beast::flat_buffer buf;
    ws.read(buf);
    type = json::parse(beast::buffers_to_string(buf.data()))["type"];
  }
  EXPECT_EQ(type, "error");
  // Stopping the daemon closes the socket with a close frame (the client keeps reading meanwhile,
  // as a real one would, and answers it).
  std::thread stopper([this] { srv->stop(); });
  boost::system::error_code ec;
  for (int i = 0; i < 20 && !ec; ++i) {
    beast::flat_buffer rest;
    ws.read(rest, ec);
  }
  stopper.join();
  EXPECT_EQ(ec, beast::websocket::error::closed) << ec.message();
}

TEST_F(Daemon, MetricsKeepClientChosenNamesOutOfTheirLabels) {
  raw_exchange("FROBNICATE /random/path/123 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", std::chrono::milliseconds(500));
  EXPECT_EQ(call("GET", "/healthz").status, 200);
  auto m = call("GET", "/metrics");
  ASSERT_EQ(m.status, 200);
  EXPECT_EQ(m.raw.find("FROBNICATE"), std::string::npos);
  EXPECT_EQ(m.raw.find("/random/path"), std::string::npos);
  EXPECT_NE(m.raw.find(R"(method="other")"), std::string::npos) << m.raw.substr(0, 2000);
  EXPECT_NE(m.raw.find(R"(route="/healthz")"), std::string::npos);
}

TEST_F(Daemon, WebSocketFromAnotherOriginIsRefused) {
  const std::string upgrade = "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(srv->port()) +
                              "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                              "Sec-WebSocket-Version: 13\r\n";
  const std::string evil = raw_exchange(upgrade + "Origin: http://evil.example\r\n\r\n");
  EXPECT_EQ(evil.rfind("HTTP/1.1 401", 0), 0u) << evil;
  const std::string same = raw_exchange(upgrade + "Origin: http://127.0.0.1:" + std::to_string(srv->port()) + "\r\n\r\n",
                                        std::chrono::milliseconds(500));
  EXPECT_EQ(same.rfind("HTTP/1.1 101", 0), 0u) << same;
}

TEST_F(Daemon, TokenIsRequiredWhenConfigured) {
  srv->stop();
  srv.reset();
  const fs::path token_file = data.path / "token";
  std::ofstream(token_file) << "s3cret-token-0123456789\n";
  start([&](daemon::daemon_settings& s) { s.token_file = token_file; });
  auto open = call("GET", "/healthz");
  ASSERT_EQ(open.status, 200);
  EXPECT_EQ(open.body.size(), 2u) << open.raw;  // status and version only
  EXPECT_EQ(call("GET", "/kb/documents").status, 401);
  EXPECT_EQ(call("GET", "/kb/documents", "", "application/json", {{"Authorization", "Bearer wrong-token-0123456789"}}).status, 401);
  EXPECT_EQ(call("GET", "/kb/documents", "", "application/json", {{"Authorization", "Bearer s3cret-token-0123456789"}}).status, 200);
  EXPECT_EQ(call("GET", "/kb/documents", "", "application/json", {{"Cookie", "a=b; llmaterial_token=s3cret-token-0123456789"}}).status, 200);
  const std::string ws_refused = raw_exchange(
      "GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
      "Sec-WebSocket-Version: 13\r\n\r\n");
  EXPECT_NE(ws_refused.find("401"), std::string::npos) << ws_refused;
}

// ---- the daemon with an LLM backend (the fake Ollama of tests/doubles, real sockets)


TEST_F(Daemon, AsyncUploadsAreListedWithTheirStatusUntilStoredAndFailuresKeepTheirError) {
  const std::string doc = "# Cordierite\n\nCordierite (category ceramic) has a relative permittivity of about 4.5 to 5.3 at 60 GHz.\n";
  auto r = post_form("/kb/documents?async=true", form().file("file", "cordierite.md", doc).file("file", "junk.bin", std::string(64, '\0')));
  ASSERT_EQ(r.status, 202) << r.raw;
  ASSERT_EQ(r.body["documents"].size(), 2u);
  EXPECT_EQ(r.body["documents"][0]["name"], "cordierite.md");
  EXPECT_EQ(r.body["documents"][0]["status"], "queued");
  EXPECT_TRUE(r.body["documents"][0]["id"].is_null());
  // GET answers at once (not behind the ingest) and shows each upload until it is stored or failed.
  json stored, failed;
  for (int i = 0; i < 200 && (stored.is_null() || failed.is_null()); ++i) {
    auto list = call("GET", "/kb/documents");
    ASSERT_EQ(list.status, 200) << list.raw;
    for (const auto& d : list.body["documents"]) {
      const std::string st = d["status"].get<std::string>();
      EXPECT_TRUE(st == "queued" || st == "parsing" || st == "chunking" || st == "embedding" || st == "indexing" ||
                  st == "indexed" || st == "failed") << d;
      if (d["name"] == "cordierite.md" && st == "indexed") stored = d;
      if (d["name"] == "junk.bin" && st == "failed") failed = d;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  ASSERT_FALSE(stored.is_null());
  EXPECT_TRUE(stored["id"].is_number());
  EXPECT_EQ(call("GET", "/kb/documents/" + std::to_string(stored["id"].get<long long>())).body["name"], "cordierite.md");
  ASSERT_FALSE(failed.is_null());
  EXPECT_TRUE(failed["id"].is_null());
  EXPECT_EQ(failed["error"]["type"], "invalid_document") << failed;
  // The document is searchable, and each name is listed once.
  EXPECT_EQ(call("GET", "/kb/search?q=cordierite&k=1").body["hits"][0]["document"], "cordierite.md");
  int seen = 0;
  const auto after = call("GET", "/kb/documents");
  for (const auto& d : after.body["documents"]) seen += d["name"] == "cordierite.md";
  EXPECT_EQ(seen, 1);
  EXPECT_EQ(call("POST", "/kb/documents?async=maybe", "x", "multipart/form-data; boundary=b").status, 400);
}

TEST_F(Daemon, OpenApiDescribesExactlyTheRoutesTheDaemonServes) {
  auto spec = call("GET", "/openapi.json");
  ASSERT_EQ(spec.status, 200) << spec.raw.substr(0, 200);
  EXPECT_EQ(spec.body["openapi"].get<std::string>().rfind("3.1", 0), 0u);
  // Every route api.cpp dispatches on is documented (keep this list in step with api.cpp) …
  const std::vector<std::string> routes = {"/analyze", "/identify", "/jobs/{id}", "/identifications", "/identifications/{id}",
                                           "/kb/documents", "/kb/documents/{id}", "/kb/chunks/{id}", "/kb/reindex", "/kb/search",
                                           "/calibrations", "/calibrations/active", "/calibrations/{id}", "/sources", "/sources/{id}",
                                           "/sources/{id}/identify", "/sources/{id}/background", "/sources/{id}/calibration", "/login", "/healthz",
                                           "/metrics", "/openapi.json", "/ws", "/"};
  for (const auto& r : routes) EXPECT_TRUE(spec.body["paths"].contains(r)) << r << " is served but not in openapi.json";
  // … and every documented operation exists: it is answered by its route, not by "no such route"
  // or 405 (an unknown id may well be 404 — from the route, saying what is missing).
  for (const auto& [path, ops] : spec.body["paths"].items()) {
    std::string concrete = path;
    for (const std::string param : {"{id}", "{file}"})
      if (const auto at = concrete.find(param); at != std::string::npos) concrete.replace(at, param.size(), param == "{id}" ? "999999" : "index.html");
    for (const auto& [method, op] : ops.items()) {
      std::string m = method;
      for (auto& c : m) c = char(std::toupper(static_cast<unsigned char>(c)));
      if (m != "GET" && m != "POST" && m != "PUT" && m != "DELETE" && m != "HEAD") continue;
      if (path == "/ws" || m == "HEAD") continue;  // an upgrade / no body: each tested with its own client elsewhere
      auto r = call(m, concrete, m == "GET" || m == "HEAD" || m == "DELETE" ? "" : "{}");
      EXPECT_NE(r.status, 405) << m << " " << concrete << ": " << r.raw.substr(0, 200);
      EXPECT_EQ(r.raw.find("no such route"), std::string::npos) << m << " " << concrete << ": " << r.raw.substr(0, 200);
      EXPECT_NE(r.status, 0) << m << " " << concrete;
    }
  }
}

class DaemonLlm : public Daemon {
 protected:
  void SetUp() override {}  // started by each test with its endpoint
  void start_with(const std::string& base_url) {
    start([&](daemon::daemon_settings& s) {
      s.llm_backend = "ollama";
      s.llm.endpoints = {test::endpoint("ollama", base_url, "qwen3:8b")};
    });
  }
  test::fake_ollama ollama;
};

TEST_F(DaemonLlm, TokensStreamToTheWebSocketWithThinkingApartFromTheAnswer) {
  // deepseek-r1 style: the reasoning inline in <think> tags, split across pieces.
  test::ollama_chat_script reasoning;
  reasoning.content = {"<thi", "nk>Γ_f 0.65 fits glass", " or porcelain…</th", "ink>The cup is most likely glass."};
  ollama.push_chat(reasoning);
  ollama.push_chat(test::fake_ollama::answer(test::glass_answer().dump()));
  start_with(ollama.base_url());
  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["llm_token", "result"]})");
  auto r = post_form("/identify?async=true", identify_form("glass_cup"));
  ASSERT_EQ(r.status, 202) << r.raw;
  const auto got = reader.until("result");
  ASSERT_FALSE(got.empty());
  ASSERT_EQ(got.back()["type"], "result");
  std::string thinking, answer, verdict;
  for (const auto& m : got) {
    if (m["type"] != "llm_token") continue;
    EXPECT_EQ(m["job"], r.body["job"]);
    (m["channel"] == "thinking" ? thinking : answer) += m["text"].get<std::string>();
    if (m["pass"] == "answer") verdict += m["text"].get<std::string>();
    else EXPECT_EQ(m["pass"], "reasoning") << m;
  }
  // The verdict pass is told apart: what it streamed is the JSON answer, and only that.
  EXPECT_EQ(json::parse(verdict)["material"], "soda-lime glass") << verdict;
  EXPECT_EQ(thinking, "Γ_f 0.65 fits glass or porcelain…");
  EXPECT_EQ(answer.rfind("The cup is most likely glass.", 0), 0u) << answer;
  EXPECT_NE(answer.find("soda-lime glass"), std::string::npos);  // the answer pass streams too
  EXPECT_EQ(answer.find("<think>"), std::string::npos);
  const json& id = got.back()["result"]["identification"];
  EXPECT_EQ(id["backend"], "ollama");
  EXPECT_EQ(id["material"], "soda-lime glass");
}

TEST_F(DaemonLlm, AFullJobQueueAnswers503WithRetryAfterAndLosesNothing) {
  // One job at a time; the first is held by a model that takes 1.5 s to say anything.
  test::ollama_chat_script slow = test::fake_ollama::reasoning("weighing Γ_f", "glass");
  slow.first_token_delay = std::chrono::milliseconds(1500);
  ollama.push_chat(slow);
  ollama.push_chat(test::fake_ollama::answer(test::glass_answer().dump()));
  start([&](daemon::daemon_settings& s) {
    s.llm_backend = "ollama";
    s.llm.endpoints = {test::endpoint("ollama", ollama.base_url(), "qwen3:8b")};
    s.max_jobs = 1;
  });
  auto first = post_form("/identify?async=true", identify_form("glass_cup"));
  ASSERT_EQ(first.status, 202) << first.raw;
  auto second = post_form("/identify", identify_form("glass_cup"));
  EXPECT_EQ(second.status, 503) << second.raw;
  EXPECT_EQ(second.body["error"]["type"], "unavailable");
  EXPECT_EQ(second.header("Retry-After"), "5");
  // The first job still completes; afterwards there is room again.
  const std::string job = first.body["job"].get<std::string>();
  json state;
  for (int i = 0; i < 200; ++i) {
    state = call("GET", "/jobs/" + job).body;
    if (state["state"] == "done" || state["state"] == "failed") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(state["state"], "done") << state;
  EXPECT_EQ(state["result"]["identification"]["material"], "soda-lime glass");
  ollama.set_default_chat(test::fake_ollama::answer(test::glass_answer().dump()));
  EXPECT_EQ(post_form("/analyze", identify_form("glass_cup")).status, 200);
}

TEST_F(Daemon, ConnectionsOverTheLimitGetA503AndServiceResumesWhenTheyClose) {
  srv->stop();
  srv.reset();
  start([](daemon::daemon_settings& s) { s.max_connections = 2; });
  net::io_context io;
  std::vector<net::ip::tcp::socket> idle;
  for (int i = 0; i < 2; ++i) {
    idle.emplace_back(io);
    idle.back().connect({net::ip::make_address("127.0.0.1"), srv->port()});
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // both accepted and counted
  // The third gets the 503 itself, not a reset (the daemon drains its request before closing).
  for (int i = 0; i < 3; ++i) {
    const std::string got = raw_exchange("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n", std::chrono::milliseconds(2000));
    EXPECT_EQ(got.rfind("HTTP/1.1 503", 0), 0u) << got;
    EXPECT_NE(got.find("Retry-After: 5"), std::string::npos) << got;
    EXPECT_NE(got.find("max_connections"), std::string::npos) << got;
  }
  for (auto& sock : idle) sock.close();
  bool ok = false;
  for (int i = 0; i < 50 && !ok; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    ok = raw_exchange("GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", std::chrono::milliseconds(2000))
             .rfind("HTTP/1.1 200", 0) == 0;
  }
  EXPECT_TRUE(ok) << "the daemon serves again once the idle connections are gone";
}

TEST_F(DaemonLlm, UnreachableLlmFallsBackToTheBuiltinReasoner) {
  const std::string dead = ollama.base_url();
  ollama.stop();  // nothing listens there any more
  start_with(dead);
  auto r = post_form("/identify", identify_form("metal_bottle"));
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.body["identification"]["backend"], "builtin");
  EXPECT_NE(r.body["identification"]["warnings"].dump().find("fell back"), std::string::npos) << r.body["identification"]["warnings"];
  auto h = call("GET", "/healthz");
  EXPECT_EQ(h.body["llm"]["reachable"], false);
  EXPECT_EQ(h.body["llm"]["model"], "qwen3:8b");
}

TEST_F(DaemonLlm, LlmFailingMidStreamFallsBackAndTheDaemonStaysUp) {
  test::ollama_chat_script broken;
  broken.thinking = {"weighing"};
  broken.error_mid_stream = "model runner crashed";
  ollama.set_default_chat(broken);
  start_with(ollama.base_url());
  auto r = post_form("/identify", identify_form("glass_cup"));
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.body["identification"]["backend"], "builtin");
  EXPECT_NE(r.body["identification"]["warnings"].dump().find("model runner crashed"), std::string::npos);
  EXPECT_EQ(call("GET", "/healthz").status, 200);
}

TEST_F(DaemonLlm, ModelOptionIsSentToTheServer) {
  ollama.set_models({"qwen3:8b", "llama3.2:3b"});
  ollama.push_chat(test::fake_ollama::reasoning("thinking", "glass"));
  ollama.push_chat(test::fake_ollama::answer(test::glass_answer().dump()));
  start_with(ollama.base_url());
  form f = identify_form("glass_cup");
  f.field("options", R"({"model": "llama3.2:3b"})");
  auto r = post_form("/identify", f);
  ASSERT_EQ(r.status, 200) << r.raw;
  const auto chats = ollama.requests_to("/api/chat");
  ASSERT_FALSE(chats.empty());
  EXPECT_EQ(chats.front().json["model"], "llama3.2:3b");
  EXPECT_EQ(r.body["identification"]["model"], "llama3.2:3b");
}

TEST_F(Daemon, IngestReportsEachStageOnTheWebSocket) {
  ws_reader reader(srv->port(), R"({"type": "subscribe", "topics": ["kb_progress"]})");
  std::string doc = "# Alumina\n\n";
  for (int i = 0; i < 200; ++i) doc += "Alumina (Al2O3) ceramic, grade " + std::to_string(i) + ", has a relative permittivity of 9.8 at 60 GHz.\n\n";
  form f;
  f.file("file", "alumina.md", doc);
  auto r = post_form("/kb/documents", f);
  ASSERT_EQ(r.status, 201) << r.raw;
  std::vector<std::string> stages;
  json last_embedding;
  for (int i = 0; i < 500 && (stages.empty() || stages.back() != "indexed"); ++i) {
    beast::flat_buffer buf;
    boost::system::error_code ec;
    reader.ws.read(buf, ec);
    ASSERT_FALSE(ec) << ec.message();
    const json m = json::parse(beast::buffers_to_string(buf.data()));
    if (m["type"] != "kb_progress") continue;
    EXPECT_EQ(m["document"], "alumina.md");
    if (m["stage"] == "embedding") last_embedding = m;
    if (stages.empty() || stages.back() != m["stage"]) stages.push_back(m["stage"]);
  }
  const std::vector<std::string> want = {"queued", "parsing", "chunking", "embedding", "indexing", "indexed"};
  EXPECT_EQ(stages, want);
  ASSERT_TRUE(last_embedding.is_object());
  EXPECT_EQ(last_embedding["done"], last_embedding["total"]);
  EXPECT_GT(last_embedding["total"].get<int>(), 0);
}

// ---- the real binary: signals and kill -9

/// `llmaterial serve` as a child process; its stdout read until "listening on".
struct daemon_process {
  pid_t pid = -1;
  std::string url;
  unsigned short port = 0;
  int out_fd = -1;
  daemon_process(const fs::path& data_dir) {
    int fds[2];
    if (pipe(fds) != 0) throw std::runtime_error("pipe");
    pid = fork();
    if (pid == 0) {
      dup2(fds[1], STDOUT_FILENO);
      dup2(fds[1], STDERR_FILENO);
      close(fds[0]);
      const std::string d = data_dir.string();
      execl(LLMATERIAL_CLI, LLMATERIAL_CLI, "serve", "--port", "0", "--data-dir", d.c_str(), nullptr);
      _exit(127);
    }
    close(fds[1]);
    out_fd = fds[0];
    std::string line;
    char ch;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (std::chrono::steady_clock::now() < deadline && read(out_fd, &ch, 1) == 1) {
      if (ch != '\n') {
        line += ch;
        continue;
      }
      if (line.rfind("listening on ", 0) == 0) {
        url = line.substr(13);
        port = static_cast<unsigned short>(std::stoi(url.substr(url.rfind(':') + 1)));
        return;
      }
      line.clear();
    }
    throw std::runtime_error("the daemon did not say 'listening on'");
  }
  /// Sends `sig` and waits (at most 30 s); returns the wait status.
  int signal_and_wait(int sig) {
    kill(pid, sig);
    int status = 0;
    for (int i = 0; i < 3000; ++i) {
      if (waitpid(pid, &status, WNOHANG) == pid) {
        pid = -1;
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    pid = -1;
    ADD_FAILURE() << "the daemon did not stop within 30 s of signal " << sig;
    return status;
  }
  ~daemon_process() {
    if (pid > 0) signal_and_wait(SIGKILL);
    if (out_fd >= 0) close(out_fd);
  }
};

reply fetch(const std::string& method, const std::string& url, const std::string& body = {}, const std::string& ct = "application/json") {
  llm::http_request req;
  req.method = method;
  req.url = url;
  req.body = body;
  req.headers = {{"Content-Type", ct}};
  req.timeouts.total_s = 60;
  auto r = llm::http_fetch(req);
  reply out;
  if (!r) return out;
  out.status = r->status;
  out.raw = r->body;
  out.body = json::parse(r->body, nullptr, false);
  return out;
}

TEST(DaemonProcess, SigtermStopsCleanlyAndTheHistoryIsKept) {
  temp_dir data;
  {
    daemon_process d(data.path);
    form f;
    f.file("file", "note.md", "# Note\n\nBorosilicate glass has a relative permittivity of about 4.6 at 60 GHz.\n");
    ASSERT_EQ(fetch("POST", d.url + "/kb/documents", f.done(), f.content_type()).status, 201);
    const int status = d.signal_and_wait(SIGTERM);
    ASSERT_TRUE(WIFEXITED(status)) << status;
    EXPECT_EQ(WEXITSTATUS(status), 0);
  }
  daemon_process again(data.path);
  auto list = fetch("GET", again.url + "/kb/documents");
  ASSERT_EQ(list.status, 200);
  EXPECT_NE(list.raw.find("note.md"), std::string::npos);
}

TEST(DaemonProcess, KillDuringIngestLosesNothingAcknowledgedAndLeavesNoHalfDocument) {
  temp_dir data;
  // A large document (several thousand chunks) so that the kill lands inside its ingest.
  std::string big = "# Big\n\n";
  for (int i = 0; i < 20000; ++i)
    big += "Paragraph " + std::to_string(i) + ": polyoxymethylene has a relative permittivity of 3.7 and loss tangent 0.005 at 60 GHz.\n\n";
  {
    daemon_process d(data.path);
    form small;
    small.file("file", "acknowledged.md", "# Acknowledged\n\nPTFE has a relative permittivity of 2.1 at 60 GHz.\n");
    ASSERT_EQ(fetch("POST", d.url + "/kb/documents", small.done(), small.content_type()).status, 201);
    form f;
    f.file("file", "big.md", big);
    std::thread upload([&] { fetch("POST", d.url + "/kb/documents", f.done(), f.content_type()); });
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    d.signal_and_wait(SIGKILL);
    upload.join();
  }
  daemon_process again(data.path);
  auto list = fetch("GET", again.url + "/kb/documents");
  ASSERT_EQ(list.status, 200) << list.raw;
  bool acknowledged = false;
  for (const auto& doc : list.body["documents"]) {
    if (doc["name"] == "acknowledged.md") acknowledged = true;
    if (doc["name"] == "big.md") {
      EXPECT_GT(doc["chunks"].get<int>(), 1000) << "a half document survived";
    }
  }
  EXPECT_TRUE(acknowledged);
  auto s = fetch("GET", again.url + "/kb/search?q=PTFE&k=3");
  ASSERT_EQ(s.status, 200);
  EXPECT_NE(s.raw.find("acknowledged.md"), std::string::npos);
}

TEST(DaemonSettings, RefusesAPublicAddressWithoutAToken) {
  daemon::daemon_settings s;
  s.host = "0.0.0.0";
  s.data_dir = "/tmp";
  auto problems = daemon::finalize(s);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("token"), std::string::npos) << problems[0];
}

TEST(DaemonSettings, ConfigProblemsAreOneLineEach) {
  daemon::daemon_settings s;
  auto problems = daemon::apply_config(json::parse(R"({"port": "eighty", "workers": -3, "colour": "blue", "llm": {"backend": "gpt"}})"), s,
                                       "llmaterial.json");
  ASSERT_EQ(problems.size(), 4u);
  int port = 0;
  for (const auto& p : problems) port += p.find("llmaterial.json: port must be an integer") != std::string::npos;
  EXPECT_EQ(port, 1);
}

}  // namespace
