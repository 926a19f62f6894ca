// The OpenAI-compatible client against the in-process fake (llama.cpp / vLLM / LM Studio flavours):
// SSE framing, reasoning fields, response_format, and every error shape of peers.md C.5.
#include <gtest/gtest.h>

#include <chrono>

#include "fake_openai.hpp"
#include "llm_fixtures.hpp"
#include "llmaterial/llm/llm.hpp"

using namespace llmaterial;
using namespace llmaterial::test;
using llm::llm_settings;
using nlohmann::json;

namespace {

bool contains(const std::string& hay, const std::string& needle) { return hay.find(needle) != std::string::npos; }

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct OpenAiLlm : ::testing::Test {
  fake_openai fake;
  llm::endpoint_pool pool;
  llm::llm_endpoint ep = endpoint("openai", fake.base_url(), "qwen3-8b");
  std::vector<rag::hit> hits = glass_hits();
  rag::measurement m = glass_measurement();

  tl::expected<rag::identification, std::string> run() {
    llm_settings s;
    s.endpoints = {ep};
    return llm::llm_identify(pool, s, m, hits, true);
  }
  tl::expected<llm::chat_result, llm::llm_error> one_chat(bool stream = true) {
    llm::chat_request req;
    req.messages = {{"system", "s"}, {"user", "u"}};
    req.stream = stream;
    return llm::openai_chat(ep, req);
  }
};

}  // namespace

TEST_F(OpenAiLlm, ReasoningContentThenJsonSchemaAnswer) {
  ep.api_key = "sk-local";
  fake.set_api_key("sk-local");
  fake.push_chat(fake_openai::reasoning("ε_r 6.1 fits glass per chunk 12.", "Soda-lime glass [chunk 12]."));
  fake.push_chat(fake_openai::answer(glass_answer().dump()));
  auto r = run();
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->backend, "openai");
  EXPECT_EQ(*r->model, "qwen3-8b");
  EXPECT_EQ(r->material, "soda-lime glass");
  ASSERT_TRUE(r->thinking);
  EXPECT_TRUE(contains(*r->thinking, "fits glass per chunk 12"));
  EXPECT_EQ(r->citations.size(), 2u);

  const auto reqs = fake.requests_to("/v1/chat/completions");
  ASSERT_EQ(reqs.size(), 2u);
  EXPECT_EQ(reqs[0].header("authorization"), "Bearer sk-local");
  EXPECT_EQ(reqs[0].header("accept"), "text/event-stream");
  const json& a = reqs[0].json;
  EXPECT_EQ(a["model"], "qwen3-8b");
  EXPECT_EQ(a["stream"], true);
  EXPECT_EQ(a["stream_options"]["include_usage"], true);
  EXPECT_FALSE(a.contains("response_format"));
  EXPECT_FALSE(a.contains("num_ctx"));  // no such parameter in the OpenAI layer
  EXPECT_EQ(a["messages"][0]["role"], "system");
  EXPECT_TRUE(contains(a["messages"][1]["content"], "[chunk 12] (materials.md p.1)"));
  const json& b = reqs[1].json;
  EXPECT_EQ(b["response_format"]["type"], "json_schema");
  EXPECT_EQ(b["response_format"]["json_schema"]["strict"], true);
  EXPECT_EQ(b["response_format"]["json_schema"]["schema"], rag::answer_schema());
  EXPECT_TRUE(b["response_format"]["json_schema"].contains("name"));
  EXPECT_EQ(b["messages"][2]["role"], "assistant");
  EXPECT_EQ(b["messages"][2]["content"], "Soda-lime glass [chunk 12].");
}

TEST_F(OpenAiLlm, VllmReasoningFieldAndNullUsageChoices) {
  auto s = fake_openai::reasoning("vLLM style trace");
  s.reasoning_field = "reasoning";
  s.usage_choices_null = true;
  s.keep_alive_comments = 0;
  fake.push_chat(s);
  auto r = one_chat();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->thinking, "vLLM style trace");
  EXPECT_EQ(r->content, "");
  EXPECT_EQ(r->finish_reason, "stop");
  ASSERT_TRUE(r->prompt_tokens);
  EXPECT_EQ(*r->prompt_tokens, 420);
}

TEST_F(OpenAiLlm, ThinkTagsInsideContentAreSplitOff) {
  fake.push_chat(fake_openai::reasoning("", "<think>first I compare ε_r</think>It is glass."));
  auto r = one_chat();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->content, "It is glass.");
  EXPECT_EQ(r->thinking, "first I compare ε_r");
}

TEST_F(OpenAiLlm, AnswerInsideThinkTagsAndFencesStillParses) {
  fake.push_chat(fake_openai::reasoning("r"));
  fake.push_chat(fake_openai::answer("<think>ok</think>```json\n" + glass_answer().dump() + "\n```"));
  auto r = run();
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->category, "glass");
}

TEST_F(OpenAiLlm, JsonLandingInTheReasoningFieldIsUsed) {
  fake.push_chat(fake_openai::reasoning("r"));
  auto s = fake_openai::reasoning(glass_answer().dump(), "");  // vllm#41132
  fake.push_chat(s);
  auto r = run();
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->material, "soda-lime glass");
}

TEST_F(OpenAiLlm, NonStreamedAnswerWhenTheServerIgnoresStream) {
  auto s = fake_openai::reasoning("trace", "text");
  s.ignore_stream = true;
  fake.push_chat(s);
  auto r = one_chat();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->content, "text");
  EXPECT_EQ(r->thinking, "trace");
  fake.push_chat(fake_openai::reasoning("t2", "c2"));
  auto n = one_chat(false);
  ASSERT_TRUE(n) << n.error().message;
  EXPECT_EQ(n->content, "c2");
  EXPECT_EQ(fake.requests_to("/v1/chat/completions")[1].json["stream"], false);
  EXPECT_FALSE(fake.requests_to("/v1/chat/completions")[1].json.contains("stream_options"));
}

TEST_F(OpenAiLlm, MissingDoneAfterFinishReasonIsAccepted) {
  auto s = fake_openai::reasoning("", "fine");
  s.send_done = false;
  fake.push_chat(s);
  auto r = one_chat();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->content, "fine");
}

TEST_F(OpenAiLlm, BaseUrlWithV1IsNotDoubled) {
  ep.base_url = fake.base_url() + "/v1/";
  fake.push_chat(fake_openai::reasoning("", "x"));
  ASSERT_TRUE(one_chat());
  EXPECT_EQ(fake.requests()[0].target, "/v1/chat/completions");
}

TEST_F(OpenAiLlm, EveryErrorShapeGivesItsMessage) {
  struct shape {
    int status;
    std::string body, expect;
  };
  const std::vector<shape> shapes = {
      {400, openai_error_object("This model's maximum context length is 8192 tokens", "invalid_request_error",
                                "context_length_exceeded"),
       "maximum context length is 8192 tokens (invalid_request_error, context_length_exceeded)"},
      {503, llamacpp_error(503, "Loading model", "unavailable_error"), "HTTP 503: Loading model (unavailable_error, 503)"},
      {400, R"({"error":{"code":400,"message":"request exceeds the available context size","type":"exceed_context_size_error","n_prompt_tokens":9000,"n_ctx":8192}})",
       "prompt 9000 tokens, n_ctx 8192"},
      {400, string_error("'response_format.type' must be 'json_schema' or 'text'"),
       "HTTP 400: 'response_format.type' must be 'json_schema' or 'text'"},
      {400, vllm_flat_error("Invalid schema", "BadRequestError", 400), "Invalid schema (BadRequestError, 400)"},
      {422, detail_error("Field required: messages"), "HTTP 422: Field required: messages"},
      {500, "", "HTTP 500: (empty body)"},
      {502, "<html>Bad Gateway</html>", "<html>Bad Gateway</html>"},
  };
  for (const auto& s : shapes) {
    openai_chat_script sc;
    sc.status = s.status;
    sc.error_body = s.body;
    fake.push_chat(sc);
    auto r = one_chat();
    ASSERT_FALSE(r) << s.body;
    EXPECT_EQ(r.error().status, s.status);
    EXPECT_TRUE(contains(r.error().message, s.expect)) << r.error().message;
    EXPECT_TRUE(contains(r.error().message, fake.base_url() + "/v1/chat/completions")) << r.error().message;
  }
  EXPECT_EQ(llm::error_body_message(R"({"detail":[{"loc":["body","model"],"msg":"field required"}]})"),
            "field required at [\"body\",\"model\"]");
}

TEST_F(OpenAiLlm, WrongApiKeyIs401WithAHint) {
  fake.set_api_key("right");
  ep.api_key = "wrong";
  auto r = one_chat();
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error().message, "HTTP 401: Incorrect API key provided."));
  EXPECT_TRUE(contains(r.error().message, "check api_key"));
}

TEST_F(OpenAiLlm, MidStreamErrorDataEvent) {
  auto s = fake_openai::reasoning("partial");
  s.error_mid_stream = openai_error_object("The server had an error while processing your request", "server_error", "500");
  fake.push_chat(s);
  auto r = one_chat();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().what, llm::llm_error::kind::server);
  EXPECT_TRUE(contains(r.error().message, "error mid-stream"));
  EXPECT_TRUE(contains(r.error().message, "had an error while processing"));
}

TEST_F(OpenAiLlm, MidStreamErrorAsNonStandardSseField) {
  auto s = fake_openai::reasoning("partial");
  s.error_mid_stream = llamacpp_error(500, "context shift is disabled", "server_error");
  s.error_as_sse_field = true;
  fake.push_chat(s);
  auto r = one_chat();
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error().message, "context shift is disabled")) << r.error().message;
}

TEST_F(OpenAiLlm, TruncatedStreamIsAnError) {
  auto s = fake_openai::reasoning("half");
  s.close_before_done = true;
  fake.push_chat(s);
  auto r = one_chat();
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error().message, "ended early")) << r.error().message;
}

TEST_F(OpenAiLlm, KeepAlivePingsDoNotCountAsAFirstToken) {
  auto s = fake_openai::reasoning("late");
  s.first_token_delay = std::chrono::milliseconds(3000);
  s.keep_alive_interval = std::chrono::milliseconds(50);
  fake.push_chat(s);
  ep.first_token_timeout_s = 0.4;
  ep.idle_timeout_s = 5;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = one_chat();
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 2.0);
  EXPECT_TRUE(contains(r.error().message, "no first token within 0.4 s")) << r.error().message;
}

TEST_F(OpenAiLlm, TotalTimeoutAcrossBothPasses) {
  openai_chat_script s;
  s.content = std::vector<std::string>(200, "x");
  s.piece_delay = std::chrono::milliseconds(40);
  fake.set_default_chat(s);
  ep.total_timeout_s = 0.5;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run();
  ASSERT_FALSE(r);
  EXPECT_LT(seconds_since(t0), 2.0);
  EXPECT_TRUE(contains(r.error(), "total timeout")) << r.error();
}

TEST_F(OpenAiLlm, EmbeddingsAreMatchedByIndex) {
  fake.set_embed_reversed(true);
  auto emb = llm::make_openai_embedder(ep);
  EXPECT_EQ(emb->model(), "openai:qwen3-8b");
  const std::vector<std::string> texts = {"glass", "metal plate", "wood"};
  auto v = emb->embed(texts);
  ASSERT_TRUE(v) << v.error().message;
  ASSERT_EQ(v->size(), 3u);
  for (std::size_t i = 0; i < texts.size(); ++i) {
    auto one = emb->embed(std::span<const std::string>(&texts[i], 1));
    ASSERT_TRUE(one);
    EXPECT_EQ((*one)[0], (*v)[i]) << i;
  }
  const auto reqs = fake.requests_to("/v1/embeddings");
  EXPECT_EQ(reqs[0].json["input"].size(), 3u);
  EXPECT_EQ(reqs[0].json["encoding_format"], "float");
  EXPECT_TRUE(emb->embed({})->empty());
}

TEST(SseParser, CommentsMultiLineDataAndArbitraryBoundaries) {
  const std::string wire =
      ": keep-alive\n\ndata: {\"a\":1}\n\ndata:{\"b\":2}\r\n\r\nevent: error\ndata: {\"c\":\ndata: 3}\n\n"
      "id: 7\nretry: 10\ndata: [DONE]\n\n";
  for (std::size_t step = 1; step <= wire.size(); ++step) {
    llm::sse_parser p;
    std::vector<std::pair<std::string, bool>> ev;
    int comments = 0;
    const auto on = [&](std::string_view d, bool e) { ev.emplace_back(std::string(d), e); };
    for (std::size_t i = 0; i < wire.size(); i += step)
      p.feed(std::string_view(wire).substr(i, step), on, [&] { ++comments; });
    p.finish(on);
    ASSERT_EQ(ev.size(), 4u) << step;
    EXPECT_EQ(comments, 1);
    EXPECT_EQ(ev[0].first, "{\"a\":1}");
    EXPECT_EQ(ev[1].first, "{\"b\":2}");
    EXPECT_EQ(ev[2].first, "{\"c\":\n3}");
    EXPECT_TRUE(ev[2].second);
    EXPECT_EQ(ev[3].first, "[DONE]");
    EXPECT_FALSE(ev[3].second);
  }
}

TEST(SseParser, LastEventWithoutBlankLineIsFlushed) {
  llm::sse_parser p;
  std::vector<std::string> ev;
  const auto on = [&](std::string_view d, bool) { ev.emplace_back(d); };
  p.feed("data: [DONE]", on);
  EXPECT_TRUE(ev.empty());
  p.finish(on);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0], "[DONE]");
}

TEST(AnswerParsing, ThinkTagVariants) {
  EXPECT_EQ(llm::split_think_tags("<think>a</think>b").first, "b");
  EXPECT_EQ(llm::split_think_tags("<think>a</think>b").second, "a");
  // The template opened <think> in the prompt: only the closing tag arrives.
  EXPECT_EQ(llm::split_think_tags("a</think>b").second, "a");
  EXPECT_EQ(llm::split_think_tags("a</think>b").first, "b");
  // Cut off while thinking.
  EXPECT_EQ(llm::split_think_tags("x<think>still going").first, "x");
  EXPECT_EQ(llm::split_think_tags("x<think>still going").second, "still going");
  EXPECT_FALSE(llm::parse_answer_json("<think>{}</think>no json here"));
  auto bad = llm::parse_answer_json("{\"a\": }");
  ASSERT_FALSE(bad);
  EXPECT_TRUE(contains(bad.error(), "not valid JSON")) << bad.error();
  EXPECT_EQ(*llm::parse_answer_json("Sure! {\"a\": 1} Hope that helps."), json({{"a", 1}}));
}

TEST_F(OpenAiLlm, NoModelConfiguredUsesTheOneTheServerServes) {
  // vLLM and LM Studio route by model and refuse a name they do not serve: without --model the
  // client asks GET /v1/models and uses what is listed.
  fake.set_models({"Qwen/Qwen2.5-7B-Instruct"});
  fake.set_route_by_model(true);
  ep.model = "";
  fake.push_chat(fake_openai::reasoning("", "Soda-lime glass [chunk 12]."));
  fake.push_chat(fake_openai::answer(glass_answer().dump()));
  auto r = run();
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(*r->model, "Qwen/Qwen2.5-7B-Instruct");
  EXPECT_EQ(fake.requests_to("/v1/models").size(), 1u);
  for (const auto& q : fake.requests_to("/v1/chat/completions")) EXPECT_EQ(q.json["model"], "Qwen/Qwen2.5-7B-Instruct");
  for (const auto& w : r->warnings) EXPECT_FALSE(contains(w, "first of")) << w;

  // Several served: the first, with a warning that says how to choose.
  fake.set_models({"llama-3.2-3b", "qwen3-8b"});
  fake.push_chat(fake_openai::reasoning("", "Soda-lime glass [chunk 12]."));
  fake.push_chat(fake_openai::answer(glass_answer().dump()));
  r = run();
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(*r->model, "llama-3.2-3b");
  bool warned = false;
  for (const auto& w : r->warnings) warned |= contains(w, "first of the 2") && contains(w, "--model");
  EXPECT_TRUE(warned);

  // Nothing served, or no model list at all: a clear error naming the URL, no chat request.
  ep.model = "";
  const auto chats_before = fake.requests_to("/v1/chat/completions").size();
  fake.set_models({});
  r = run();
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "/v1/models lists no model")) << r.error();
  fake.set_models_status(500);
  r = run();
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "/v1/models")) << r.error();
  EXPECT_EQ(fake.requests_to("/v1/chat/completions").size(), chats_before);
  fake.set_models_status(200);
  fake.set_models({"llama-3.2-3b", "qwen3-8b"});

  // A name the server does not serve is its 404, reported with the server's message.
  ep.model = "default";
  r = run();
  ASSERT_FALSE(r);
  EXPECT_TRUE(contains(r.error(), "The model `default` does not exist")) << r.error();
}
