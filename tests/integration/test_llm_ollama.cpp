// The Ollama client against the in-process fake Ollama (tests/doubles/fake_ollama): wire format of
// the requests, the two-pass protocol, retries, and every failure path, all bounded in time.
#include <gtest/gtest.h>

#include <chrono>

#include "fake_ollama.hpp"
#include "llm_fixtures.hpp"
#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"

using namespace llmaterial;
using namespace llmaterial::test;
using llm::llm_settings;
using nlohmann::json;

namespace {

llm_settings settings_for(const llm::llm_endpoint& e) {
  llm_settings s;
  s.endpoints = {e};
  return s;
}

bool contains(const std::string& hay, const std::string& needle) { return hay.find(needle) != std::string::npos; }

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Each test gets its own pool so health state never leaks between tests.
struct OllamaLlm : ::testing::Test {
  fake_ollama fake;
  llm::endpoint_pool pool;
  llm::llm_endpoint ep = endpoint("ollama", fake.base_url(), "qwen3:8b");
  std::vector<rag::hit> hits = glass_hits();
  rag::measurement m = glass_measurement();

  tl::expected<rag::identification, std::string> run(const llm_settings& s, bool rag = true) {
    return llm::llm_identify(pool, s, m, hits, rag);
  }
};

}  // namespace

TEST_F(OllamaLlm, ReasonsWithThinkingThenAnswersUnderTheSchema) {
  fake.push_chat(fake_ollama::reasoning("The permittivity 6.1 sits in the glass range of chunk 12.",
                                        "Conclusion: soda-lime glass [chunk 12]."));
  fake.push_chat(fake_ollama::answer(glass_answer().dump()));
  auto r = run(settings_for(ep));
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->material, "soda-lime glass");
  EXPECT_EQ(r->category, "glass");
  EXPECT_EQ(r->backend, "ollama");
  ASSERT_TRUE(r->model);
  EXPECT_EQ(*r->model, "qwen3:8b");
  EXPECT_TRUE(r->rag);
  ASSERT_TRUE(r->thinking);
  EXPECT_TRUE(contains(*r->thinking, "glass range of chunk 12")) << *r->thinking;
  EXPECT_TRUE(contains(*r->thinking, "Conclusion"));
  ASSERT_EQ(r->citations.size(), 2u);
  EXPECT_EQ(r->citations[0].chunk_id, 12);
  EXPECT_EQ(r->citations[0].document, "materials.md");
  EXPECT_FALSE(r->citations[0].page);  // Markdown has no pages
  EXPECT_TRUE(contains(r->citations[0].text, "Soda-lime"));
  EXPECT_EQ(r->citations[1].document, "plastics.pdf");
  ASSERT_TRUE(r->citations[1].page);
  EXPECT_EQ(*r->citations[1].page, 3);
  EXPECT_TRUE(r->warnings.empty()) << r->warnings[0];

  const auto reqs = fake.requests_to("/api/chat");
  ASSERT_EQ(reqs.size(), 2u);
  const json& first = reqs[0].json;
  EXPECT_EQ(first["model"], "qwen3:8b");
  EXPECT_EQ(first["stream"], true);
  EXPECT_EQ(first["think"], true);
  EXPECT_FALSE(first.contains("format"));
  EXPECT_EQ(first["options"]["num_ctx"], 8192);
  EXPECT_EQ(first["options"]["temperature"], 0);
  EXPECT_TRUE(first["options"].contains("num_predict"));
  EXPECT_EQ(first["keep_alive"], "10m");
  ASSERT_EQ(first["messages"].size(), 2u);
  EXPECT_EQ(first["messages"][0]["role"], "system");
  EXPECT_TRUE(contains(first["messages"][0]["content"], "unknown"));
  const std::string user = first["messages"][1]["content"];
  EXPECT_EQ(first["messages"][1]["role"], "user");
  for (const char* s : {"[chunk 12] (materials.md p.1)", "[chunk 15] (plastics.pdf p.3)", "[chunk 20]",
                        "relative permittivity ε_r [relative_permittivity]: 6.1 (68 % interval 5.4 to 6.9)",
                        "0.0031 m²", "38.2 dB", "0.82 m", "normalization: geometry", "conductor_like: no",
                        "\"shape\":\"cylinder\"", "background subtracted", "step by step"})
    EXPECT_TRUE(contains(user, s)) << s << "\n" << user;
  const json& second = reqs[1].json;
  EXPECT_EQ(second["format"], rag::answer_schema());
  EXPECT_EQ(second["think"], false);
  EXPECT_EQ(second["stream"], true);
  const auto& msgs = second["messages"];
  ASSERT_EQ(msgs.size(), 4u);
  EXPECT_EQ(msgs[2]["role"], "assistant");
  EXPECT_TRUE(contains(msgs[2]["content"], "Conclusion: soda-lime glass"));
  EXPECT_EQ(msgs[3]["role"], "user");
  EXPECT_TRUE(contains(msgs[3]["content"], "only from: 12, 15, 20"));
}

TEST_F(OllamaLlm, InvalidJsonIsRetriedOnceWithTheProblem) {
  fake.push_chat(fake_ollama::reasoning("thinking"));
  fake.push_chat(fake_ollama::answer("{\"material\": \"glass\", \"category\": "));  // cut-off JSON
  fake.push_chat(fake_ollama::answer(glass_answer().dump()));
  auto r = run(settings_for(ep));
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->material, "soda-lime glass");
  ASSERT_EQ(r->warnings.size(), 1u);
  EXPECT_TRUE(contains(r->warnings[0], "answer 1 was invalid")) << r->warnings[0];
  const auto reqs = fake.requests_to("/api/chat");
  ASSERT_EQ(reqs.size(), 3u);
  const auto& msgs = reqs[2].json["messages"];
  EXPECT_EQ(reqs[2].json["format"], rag::answer_schema());
  EXPECT_TRUE(contains(msgs.back()["content"], "not valid JSON")) << msgs.back()["content"];
}

TEST_F(OllamaLlm, SchemaViolationTwiceFailsWithTheReason) {
  json bad = glass_answer();
  bad["category"] = "stone";
  fake.push_chat(fake_ollama::reasoning("thinking"));
  fake.push_chat(fake_ollama::answer(bad.dump()));
  fake.push_chat(fake_ollama::answer(bad.dump()));
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "invalid after 2 attempt(s)")) << r.error();
  EXPECT_TRUE(contains(r.error(), "category 'stone' is not one of")) << r.error();
  EXPECT_TRUE(contains(r.error(), fake.base_url()));
  EXPECT_EQ(fake.requests_to("/api/chat").size(), 3u);
  EXPECT_TRUE(pool.healthy(ep));  // a bad answer is no health problem
}

TEST_F(OllamaLlm, InventedChunkIdsAreDroppedWithAWarning) {
  json a = glass_answer();
  a["cited_chunk_ids"] = {12, 404};
  fake.push_chat(fake_ollama::reasoning("thinking"));
  fake.push_chat(fake_ollama::answer(a.dump()));
  auto r = run(settings_for(ep));
  ASSERT_TRUE(r) << r.error();
  ASSERT_EQ(r->citations.size(), 1u);
  EXPECT_EQ(r->citations[0].chunk_id, 12);
  ASSERT_EQ(r->warnings.size(), 1u);
  EXPECT_TRUE(contains(r->warnings[0], "404"));
}

TEST_F(OllamaLlm, WithoutRetrievalThePromptSaysSoAndNoIdsAreAllowed) {
  fake.push_chat(fake_ollama::reasoning("physics only"));
  json a = glass_answer();
  a["cited_chunk_ids"] = json::array();
  fake.push_chat(fake_ollama::answer(a.dump()));
  auto r = llm::llm_identify(pool, settings_for(ep), m, {}, false);
  ASSERT_TRUE(r) << r.error();
  EXPECT_FALSE(r->rag);
  EXPECT_TRUE(r->citations.empty());
  const auto reqs = fake.requests_to("/api/chat");
  EXPECT_TRUE(contains(reqs[0].json["messages"][1]["content"], "retrieval is disabled"));
  EXPECT_FALSE(contains(reqs[0].json["messages"][1]["content"], "[chunk"));
  EXPECT_TRUE(contains(reqs[1].json["messages"].back()["content"], "none were given"));
}

TEST_F(OllamaLlm, MidStreamErrorLineEndsTheAttempt) {
  auto s = fake_ollama::reasoning("I was thinking");
  s.error_mid_stream = "an error was encountered while running the model: CUDA error: out of memory";
  fake.push_chat(s);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 3.0);
  EXPECT_TRUE(contains(r.error(), "error mid-stream")) << r.error();
  EXPECT_TRUE(contains(r.error(), "CUDA error: out of memory")) << r.error();
  EXPECT_FALSE(pool.healthy(ep));
}

TEST_F(OllamaLlm, DoneReasonLengthIsAWarning) {
  auto s = fake_ollama::reasoning("a very long chain of thought that got cut");
  s.done_reason = "length";
  fake.push_chat(s);
  fake.push_chat(fake_ollama::answer(glass_answer().dump()));
  auto r = run(settings_for(ep));
  ASSERT_TRUE(r) << r.error();
  ASSERT_FALSE(r->warnings.empty());
  EXPECT_TRUE(contains(r->warnings[0], "done_reason \"length\"")) << r->warnings[0];
}

TEST_F(OllamaLlm, TruncatedStreamIsAnError) {
  auto s = fake_ollama::reasoning("half a thought");
  s.close_before_done = true;
  fake.push_chat(s);
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "ended before done")) << r.error();
}

TEST_F(OllamaLlm, SlowFirstTokenTimesOut) {
  auto s = fake_ollama::reasoning("late");
  s.first_token_delay = std::chrono::milliseconds(3000);
  fake.push_chat(s);
  ep.first_token_timeout_s = 0.3;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 2.0);
  EXPECT_TRUE(contains(r.error(), "no first token within 0.3 s")) << r.error();
}

TEST_F(OllamaLlm, SlowFirstTokenAfterHeadersTimesOutToo) {
  auto s = fake_ollama::reasoning("late");
  s.first_token_delay = std::chrono::milliseconds(3000);
  s.headers_first = true;
  fake.push_chat(s);
  ep.first_token_timeout_s = 0.3;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 2.0);
  EXPECT_TRUE(contains(r.error(), "no first token within 0.3 s")) << r.error();
}

TEST_F(OllamaLlm, IdleStreamTimesOut) {
  auto s = fake_ollama::reasoning("one two three four five six seven eight nine ten eleven twelve");
  s.piece_delay = std::chrono::milliseconds(2000);
  fake.push_chat(s);
  ep.idle_timeout_s = 0.3;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 2.0);
  EXPECT_TRUE(contains(r.error(), "no data for 0.3 s")) << r.error();
}

TEST_F(OllamaLlm, TotalTimeoutBoundsAStreamThatNeverEnds) {
  ollama_chat_script s;
  s.content = std::vector<std::string>(200, "tok ");
  s.piece_delay = std::chrono::milliseconds(50);
  fake.push_chat(s);
  ep.total_timeout_s = 0.6;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 2.0);
  EXPECT_TRUE(contains(r.error(), "total timeout")) << r.error();
}

TEST_F(OllamaLlm, UnknownModelIs404WithAPullHint) {
  ep.model = "llama9:70b";
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "HTTP 404")) << r.error();
  EXPECT_TRUE(contains(r.error(), "model \"llama9:70b\" not found, try pulling it first")) << r.error();
  EXPECT_TRUE(contains(r.error(), "ollama pull llama9:70b")) << r.error();
}

TEST_F(OllamaLlm, ServiceUnavailableWhileLoadingIsReported) {
  ollama_chat_script s;
  s.status = 503;
  s.error_body = R"({"error":"model is loading"})";
  fake.push_chat(s);
  auto r = run(settings_for(ep));
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "HTTP 503: model is loading")) << r.error();
}

TEST_F(OllamaLlm, ModelWithoutThinkingIsAskedAgainWithoutThinkAndInlineTagsAreSplit) {
  fake.set_thinking_capable(false);
  fake.push_chat(fake_ollama::reasoning("inline trace", "Conclusion: glass."));
  fake.push_chat(fake_ollama::answer(glass_answer().dump()));
  auto r = run(settings_for(ep));
  ASSERT_TRUE(r) << r.error();
  ASSERT_TRUE(r->thinking);
  EXPECT_TRUE(contains(*r->thinking, "inline trace"));
  EXPECT_FALSE(contains(*r->thinking, "<think>"));
  const auto reqs = fake.requests_to("/api/chat");
  ASSERT_EQ(reqs.size(), 3u);  // 400, the retry without think, the answer
  EXPECT_EQ(reqs[0].json["think"], true);
  EXPECT_FALSE(reqs[1].json.contains("think"));
  // The answer pass sees the conclusion, not the tags.
  EXPECT_EQ(reqs[2].json["messages"][2]["content"], "Conclusion: glass.");
}

TEST_F(OllamaLlm, SmallContextDropsTheLowestRankedChunksWithAWarning) {
  hits[2].chunk.text = std::string(6000, 'x');
  hits[1].chunk.text = std::string(6000, 'y');
  ep.num_ctx = 3000;
  fake.push_chat(fake_ollama::reasoning("ok"));
  json a = glass_answer();
  a["cited_chunk_ids"] = {12};
  fake.push_chat(fake_ollama::answer(a.dump()));
  auto r = run(settings_for(ep));
  ASSERT_TRUE(r) << r.error();
  ASSERT_FALSE(r->warnings.empty());
  EXPECT_TRUE(contains(r->warnings[0], "num_ctx 3000")) << r->warnings[0];
  EXPECT_TRUE(contains(r->warnings[0], "15, 20")) << r->warnings[0];
  const auto reqs = fake.requests_to("/api/chat");
  const std::string user = reqs[0].json["messages"][1]["content"];
  EXPECT_TRUE(contains(user, "[chunk 12]"));
  EXPECT_FALSE(contains(user, "[chunk 15]"));
  EXPECT_FALSE(contains(user, "[chunk 20]"));
  EXPECT_EQ(reqs[0].json["options"]["num_ctx"], 3000);
  EXPECT_LE(llm::estimate_tokens(user), 3000);
}

TEST_F(OllamaLlm, KeepAliveNumberIsSentAsANumber) {
  ep.keep_alive = "-1";
  fake.push_chat(fake_ollama::reasoning("t"));
  fake.push_chat(fake_ollama::answer(glass_answer().dump()));
  ASSERT_TRUE(run(settings_for(ep)));
  EXPECT_EQ(fake.requests_to("/api/chat")[0].json["keep_alive"], -1);
}

TEST_F(OllamaLlm, NonStreamedChatIsOneObject) {
  fake.push_chat(fake_ollama::reasoning("trace", "text"));
  llm::chat_request req;
  req.messages = {{"user", "hi"}};
  req.stream = false;
  req.think = true;
  auto r = llm::ollama_chat(ep, req);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->content, "text");
  EXPECT_EQ(r->thinking, "trace");
  EXPECT_EQ(r->finish_reason, "stop");
  ASSERT_TRUE(r->prompt_tokens);
  EXPECT_EQ(*r->prompt_tokens, 420);
  EXPECT_EQ(fake.requests_to("/api/chat")[0].json["stream"], false);
}

TEST_F(OllamaLlm, UnreachableEndpointFallsBackToBuiltinNamingTheUrl) {
  const std::string url = "http://127.0.0.1:" + std::to_string(closed_port());
  auto dead = endpoint("ollama", url, "qwen3:8b");
  llm::global_llm_pool().reset();
  const llm_settings s = settings_for(dead);
  const auto t0 = std::chrono::steady_clock::now();
  const auto id = llm::identify_with_fallback(&s, m, hits, true);
  EXPECT_LT(seconds_since(t0), 3.0);
  EXPECT_EQ(id.backend, "builtin");
  ASSERT_FALSE(id.warnings.empty());
  const std::string& w = id.warnings.back();
  EXPECT_TRUE(contains(w, "fell back to builtin")) << w;
  EXPECT_TRUE(contains(w, "cannot connect to " + url + ": connection refused")) << w;
  llm::global_llm_pool().reset();
}

TEST_F(OllamaLlm, NoSettingsMeansBuiltinWithoutWarnings) {
  const auto a = llm::identify_with_fallback(nullptr, m, hits, true);
  const auto b = rag::builtin_identify(m, hits, true);
  EXPECT_EQ(a.backend, "builtin");
  EXPECT_EQ(a.material, b.material);
  EXPECT_EQ(a.warnings, b.warnings);
  llm_settings empty;
  EXPECT_EQ(llm::identify_with_fallback(&empty, m, hits, true).backend, "builtin");
}

TEST_F(OllamaLlm, EmbedderSendsABatchAndNormalises) {
  auto emb_ep = endpoint("ollama", fake.base_url(), "nomic-embed-text");
  auto emb = llm::make_ollama_embedder(emb_ep);
  EXPECT_EQ(emb->model(), "ollama:nomic-embed-text");
  const std::vector<std::string> texts = {"soda-lime glass", "PTFE", "aluminium plate"};
  auto v = emb->embed(texts);
  ASSERT_TRUE(v) << v.error().message;
  ASSERT_EQ(v->size(), 3u);
  for (const auto& x : *v) {
    ASSERT_EQ(x.size(), 8u);
    double n = 0;
    for (float f : x) n += double(f) * f;
    EXPECT_NEAR(n, 1.0, 1e-5);
  }
  EXPECT_EQ(emb->dimension(), 8);
  const auto reqs = fake.requests_to("/api/embed");
  ASSERT_EQ(reqs.size(), 1u);
  EXPECT_EQ(reqs[0].json["input"].size(), 3u);
  EXPECT_EQ(reqs[0].json["truncate"], false);
  EXPECT_EQ(reqs[0].json["model"], "nomic-embed-text");
}

TEST_F(OllamaLlm, EmbedderDimensionIsProbedWhenAskedFirst) {
  fake.set_embed_dimension(16);
  auto emb = llm::make_ollama_embedder(endpoint("ollama", fake.base_url(), "nomic-embed-text"));
  EXPECT_EQ(emb->dimension(), 16);
  EXPECT_EQ(fake.requests_to("/api/embed").size(), 1u);
  EXPECT_EQ(emb->dimension(), 16);
  EXPECT_EQ(fake.requests_to("/api/embed").size(), 1u);  // cached
}

TEST_F(OllamaLlm, EmbedderErrorsAreBackendErrorsNamingTheServer) {
  auto emb = llm::make_ollama_embedder(endpoint("ollama", fake.base_url(), "missing-embedder"));
  const std::vector<std::string> texts = {"x"};
  auto v = emb->embed(texts);
  ASSERT_FALSE(v);
  EXPECT_EQ(v.error().kind, rag::error_kind::backend);
  EXPECT_TRUE(contains(v.error().message, fake.base_url())) << v.error().message;
  EXPECT_TRUE(contains(v.error().message, "HTTP 404")) << v.error().message;

  auto dead = llm::make_ollama_embedder(
      endpoint("ollama", "http://127.0.0.1:" + std::to_string(closed_port()), "nomic-embed-text"));
  auto d = dead->embed(texts);
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().kind, rag::error_kind::backend);
  EXPECT_TRUE(contains(d.error().message, "connection refused")) << d.error().message;
  EXPECT_EQ(dead->dimension(), 0);
}

TEST(HttpClient, UrlsAreParsedAndHttpsIsRefused) {
  auto u = llm::parse_http_url("http://gpu-node-3:8000/v1/");
  ASSERT_TRUE(u) << u.error();
  EXPECT_EQ(u->host, "gpu-node-3");
  EXPECT_EQ(u->port, "8000");
  EXPECT_EQ(u->prefix, "/v1");
  auto v6 = llm::parse_http_url("http://[::1]:11434");
  ASSERT_TRUE(v6);
  EXPECT_EQ(v6->host, "::1");
  EXPECT_EQ(llm::parse_http_url("http://localhost")->port, "80");
  auto s = llm::parse_http_url("https://api.openai.com/v1");
  ASSERT_FALSE(s);
  EXPECT_TRUE(contains(s.error(), "only http:// is supported")) << s.error();
  EXPECT_FALSE(llm::parse_http_url("localhost:11434"));
  EXPECT_FALSE(llm::parse_http_url("http://host:99999"));
}

TEST(HttpClient, ConnectionRefusedSaysWhere) {
  const std::string port = std::to_string(closed_port());
  llm::http_request req;
  req.url = "http://127.0.0.1:" + port + "/api/tags";
  auto r = llm::http_fetch(req);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().what, llm::http_error::kind::connect);
  EXPECT_EQ(r.error().message, "cannot connect to http://127.0.0.1:" + port + ": connection refused");
}

TEST(HttpClient, StreamsChunkedBodiesPieceByPiece) {
  fake_http_server srv([](const recorded_request&, response_writer& w) {
    w.begin_chunked(200, "application/x-ndjson");
    for (int i = 0; i < 5; ++i) {
      w.chunk("{\"i\":" + std::to_string(i) + "}\n");
      w.pause(std::chrono::milliseconds(20));
    }
    w.end_chunked();
  });
  llm::http_request req;
  req.method = "POST";
  req.url = srv.base_url() + "/stream";
  req.body = "{}";
  std::string all;
  int pieces = 0;
  auto r = llm::http_fetch(req, [&](std::string_view p) {
    all += p;
    ++pieces;
    return true;
  });
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->status, 200);
  EXPECT_TRUE(r->complete);
  EXPECT_GE(pieces, 2);
  EXPECT_EQ(all, "{\"i\":0}\n{\"i\":1}\n{\"i\":2}\n{\"i\":3}\n{\"i\":4}\n");
  EXPECT_EQ(srv.requests()[0].header("content-type"), "application/json");
}

TEST(HttpClient, ErrorBodiesAreCollectedEvenWithASink) {
  fake_http_server srv([](const recorded_request&, response_writer& w) {
    w.send(500, "application/json", R"({"error":"boom"})");
  });
  llm::http_request req;
  req.url = srv.base_url() + "/x";
  bool called = false;
  auto r = llm::http_fetch(req, [&](std::string_view) { return called = true; });
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 500);
  EXPECT_EQ(r->body, R"({"error":"boom"})");
  EXPECT_FALSE(called);
}

TEST(HttpClient, NdjsonSplitterHandlesArbitraryBoundaries) {
  const std::string wire = "{\"a\":1}\n\n{\"b\":\"x\\ny\"}\r\n{\"c\":3}";
  for (std::size_t step = 1; step <= wire.size(); ++step) {
    llm::ndjson_splitter sp;
    std::vector<std::string> lines;
    for (std::size_t i = 0; i < wire.size(); i += step)
      sp.feed(std::string_view(wire).substr(i, step), [&](std::string_view l) { lines.emplace_back(l); });
    sp.finish([&](std::string_view l) { lines.emplace_back(l); });
    ASSERT_EQ(lines.size(), 3u) << step;
    EXPECT_EQ(lines[1], "{\"b\":\"x\\ny\"}");
    EXPECT_EQ(lines[2], "{\"c\":3}");
  }
}
