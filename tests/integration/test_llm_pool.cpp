// Several endpoints as a pool: order of health, cooldown, health checks, mixed kinds, concurrency.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "fake_ollama.hpp"
#include "fake_openai.hpp"
#include "llm_fixtures.hpp"
#include "llmaterial/llm/llm.hpp"

using namespace llmaterial;
using namespace llmaterial::test;
using llm::llm_settings;

namespace {

bool contains(const std::string& hay, const std::string& needle) { return hay.find(needle) != std::string::npos; }

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string dead_url() { return "http://127.0.0.1:" + std::to_string(closed_port()); }

void script_success(fake_ollama& f) {
  f.push_chat(fake_ollama::reasoning("thinking"));
  f.push_chat(fake_ollama::answer(glass_answer().dump()));
}

struct LlmPool : ::testing::Test {
  llm::endpoint_pool pool;
  rag::measurement m = glass_measurement();
  std::vector<rag::hit> hits = glass_hits();
};

}  // namespace

TEST_F(LlmPool, DeadFirstEndpointIsSkippedAfterItFailed) {
  fake_ollama live;
  const std::string dead = dead_url();
  llm_settings s;
  s.endpoints = {endpoint("ollama", dead, "qwen3:8b"), endpoint("ollama", live.base_url(), "qwen3:8b")};
  s.unhealthy_for_s = 60;

  script_success(live);
  auto r = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->backend, "ollama");
  ASSERT_FALSE(r->warnings.empty());
  EXPECT_TRUE(contains(r->warnings[0], "answered by ollama at " + live.base_url())) << r->warnings[0];
  EXPECT_TRUE(contains(r->warnings[0], "cannot connect to " + dead)) << r->warnings[0];
  EXPECT_FALSE(pool.healthy(s.endpoints[0]));
  EXPECT_TRUE(pool.healthy(s.endpoints[1]));

  // Second call: the dead endpoint is not even tried.
  script_success(live);
  auto again = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_TRUE(again) << again.error();
  ASSERT_FALSE(again->warnings.empty());
  EXPECT_TRUE(contains(again->warnings[0], "skipped, unhealthy for another")) << again->warnings[0];
}

TEST_F(LlmPool, CooledDownEndpointIsHealthCheckedBeforeUse) {
  fake_ollama node;
  llm_settings s;
  s.endpoints = {endpoint("ollama", node.base_url(), "qwen3:8b")};
  s.unhealthy_for_s = 0.2;
  ollama_chat_script busy;
  busy.status = 503;
  busy.error_body = R"({"error":"server busy, please try again.  maximum pending requests exceeded"})";
  node.push_chat(busy);
  auto r = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "HTTP 503")) << r.error();
  EXPECT_FALSE(pool.healthy(s.endpoints[0]));

  // Within the cooldown: no request reaches the node.
  auto skipped = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_FALSE(skipped);
  EXPECT_TRUE(contains(skipped.error(), "skipped")) << skipped.error();
  EXPECT_EQ(node.requests().size(), 1u);

  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  script_success(node);
  auto ok = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_TRUE(ok) << ok.error();
  EXPECT_EQ(node.requests_to("/api/tags").size(), 1u);
  EXPECT_TRUE(pool.healthy(s.endpoints[0]));
}

TEST_F(LlmPool, FailingHealthCheckKeepsTheEndpointOut) {
  fake_ollama node;
  node.set_tags_status(503);
  llm::llm_endpoint e = endpoint("ollama", node.base_url(), "qwen3:8b");
  pool.mark_failed(e, "earlier failure", 0);
  std::vector<std::string> skipped;
  const auto order = pool.order({e}, 30, &skipped);
  EXPECT_TRUE(order.empty());
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_TRUE(contains(skipped[0], "health check failed")) << skipped[0];
  EXPECT_EQ(node.requests_to("/api/chat").size(), 0u);
}

TEST_F(LlmPool, HealthChecksSpeakEachApi) {
  fake_ollama o;
  EXPECT_TRUE(llm::check_health(endpoint("ollama", o.base_url(), "qwen3:8b")));
  EXPECT_TRUE(llm::check_health(endpoint("ollama", o.base_url(), "nomic-embed-text")));  // :latest
  auto missing = llm::check_health(endpoint("ollama", o.base_url(), "mistral"));
  ASSERT_FALSE(missing);
  EXPECT_TRUE(contains(missing.error().message, "model 'mistral' is not installed")) << missing.error().message;

  fake_openai v;
  EXPECT_TRUE(llm::check_health(endpoint("openai", v.base_url(), "anything")));
  EXPECT_EQ(v.requests_to("/v1/models").size(), 1u);
  v.set_models_status(503);
  auto loading = llm::check_health(endpoint("openai", v.base_url(), "anything"));
  ASSERT_FALSE(loading);
  EXPECT_TRUE(contains(loading.error().message, "Loading model")) << loading.error().message;

  auto dead = llm::check_health(endpoint("openai", dead_url(), "x"));
  ASSERT_FALSE(dead);
  EXPECT_EQ(dead.error().what, llm::llm_error::kind::unreachable);
}

TEST_F(LlmPool, AllFailingNamesEveryEndpointAndWhy) {
  fake_openai loading;
  openai_chat_script s503;
  s503.status = 503;
  s503.error_body = llamacpp_error(503, "Loading model", "unavailable_error");
  loading.push_chat(s503);
  const std::string dead = dead_url();
  llm_settings s;
  s.endpoints = {endpoint("ollama", dead, "qwen3:8b"), endpoint("openai", loading.base_url(), "qwen3-8b")};
  const auto t0 = std::chrono::steady_clock::now();
  auto r = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 3.0);
  EXPECT_TRUE(contains(r.error(), "ollama at " + dead + " (model qwen3:8b): cannot connect")) << r.error();
  EXPECT_TRUE(contains(r.error(), "openai at " + loading.base_url() + " (model qwen3-8b)")) << r.error();
  EXPECT_TRUE(contains(r.error(), "Loading model")) << r.error();

  const auto id = llm::identify_with_fallback(&s, m, hits, true);  // global pool: fresh endpoints
  EXPECT_EQ(id.backend, "builtin");
  ASSERT_FALSE(id.warnings.empty());
  EXPECT_TRUE(contains(id.warnings.back(), "fell back to builtin")) << id.warnings.back();
  EXPECT_TRUE(contains(id.warnings.back(), dead)) << id.warnings.back();
  llm::global_llm_pool().reset();
}

TEST_F(LlmPool, MixedKindsFallThroughToTheOpenAiServer) {
  fake_ollama ollama;
  fake_openai vllm;
  ollama.set_models({});  // every model 404
  vllm.push_chat(fake_openai::reasoning("trace"));
  vllm.push_chat(fake_openai::answer(glass_answer().dump()));
  llm_settings s;
  s.endpoints = {endpoint("ollama", ollama.base_url(), "qwen3:8b"), endpoint("openai", vllm.base_url(), "qwen3-8b")};
  auto r = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->backend, "openai");
  EXPECT_TRUE(contains(r->warnings[0], "HTTP 404")) << r->warnings[0];
}

TEST_F(LlmPool, ConcurrentCallsShareThePoolSafely) {
  fake_ollama a, b;
  ollama_chat_script always;
  always.content = {glass_answer().dump()};  // valid as reasoning text and as the answer
  a.set_default_chat(always);
  b.set_default_chat(always);
  llm_settings s;
  s.endpoints = {endpoint("ollama", dead_url(), "qwen3:8b"), endpoint("ollama", a.base_url(), "qwen3:8b"),
                 endpoint("ollama", b.base_url(), "qwen3:8b")};
  std::atomic<int> ok{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < 8; ++i)
    threads.emplace_back([&] {
      for (int k = 0; k < 3; ++k)
        if (auto r = llm::llm_identify(pool, s, m, hits, true); r && r->material == "soda-lime glass") ++ok;
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(ok.load(), 24);
  EXPECT_FALSE(pool.healthy(s.endpoints[0]));
  EXPECT_TRUE(pool.healthy(s.endpoints[1]));
}

TEST_F(LlmPool, UnknownKindIsAnErrorNotACrash) {
  llm_settings s;
  s.endpoints = {endpoint("anthropic", "http://127.0.0.1:1", "x")};
  auto r = llm::llm_identify(pool, s, m, hits, true);
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "unknown LLM kind 'anthropic'")) << r.error();
  llm_settings none;
  EXPECT_FALSE(llm::llm_identify(pool, none, m, hits, true));
}

TEST(LlmSettings, ReadsAPoolFromConfigAndNamesMistakes) {
  const auto j = nlohmann::json::parse(R"({
    "endpoints": [
      {"kind": "openai", "base_url": "http://gpu-1:8000/v1", "model": "Qwen/Qwen3-8B", "api_key": "k",
       "first_token_timeout_s": 300, "num_ctx": 32768},
      {"kind": "ollama", "url": "http://127.0.0.1:11434", "model": "qwen3:8b", "keep_alive": -1, "think": false}
    ],
    "max_retries_invalid": 2, "unhealthy_for_s": 10})");
  auto s = llm::llm_settings_from_json(j);
  ASSERT_TRUE(s) << s.error();
  ASSERT_EQ(s->endpoints.size(), 2u);
  EXPECT_EQ(s->endpoints[0].num_ctx, 32768);
  EXPECT_EQ(s->endpoints[0].first_token_timeout_s, 300);
  EXPECT_EQ(s->endpoints[1].base_url, "http://127.0.0.1:11434");
  EXPECT_EQ(s->endpoints[1].keep_alive, "-1");
  EXPECT_FALSE(s->endpoints[1].think);
  EXPECT_EQ(s->max_retries_invalid, 2);
  EXPECT_EQ(llm::to_json(*s)["endpoints"][0]["api_key"], "***");

  const auto err = [](const char* text) {
    auto r = llm::llm_settings_from_json(nlohmann::json::parse(text));
    return r ? std::string("(accepted)") : r.error();
  };
  EXPECT_EQ(err(R"({"kind":"ollama","base_url":"http://h:1","modle":"x"})"), "unknown key 'modle' in llm");
  EXPECT_EQ(err(R"({"endpoints":[{"kind":"vllm","base_url":"http://h:1","model":"x"}]})"),
            "llm.endpoints[0].kind 'vllm' is not ollama or openai");
  EXPECT_TRUE(contains(err(R"({"kind":"openai","base_url":"https://api.x.com","model":"x"})"), "only http://"));
  EXPECT_EQ(err(R"({"kind":"ollama","base_url":"http://h:1","model":"x","num_ctx":100})"),
            "llm.num_ctx must be an integer of at least 512 tokens");
  EXPECT_EQ(err(R"({"kind":"ollama","base_url":"http://h:1"})"), "llm.model is required");
}
