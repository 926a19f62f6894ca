// think_splitter: inline <think> tags split off streamed content, whatever the piece boundaries.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "llmaterial/llm/llm.hpp"

using llmaterial::llm::think_splitter;

namespace {

struct collected {
  std::string thinking, answer;
};

collected run(const std::vector<std::string>& pieces) {
  collected c;
  think_splitter s;
  auto emit = [&](std::string_view channel, std::string_view text) { (channel == "thinking" ? c.thinking : c.answer) += text; };
  for (const auto& p : pieces) s.feed(p, emit);
  s.finish(emit);
  return c;
}

TEST(ThinkSplitter, SplitsInlineTagsAtEveryPieceBoundary) {
  const std::string text = "<think>Γ_f 0.65: glass < porcelain?</think>The cup is glass <b>.";
  for (std::size_t cut = 0; cut <= text.size(); ++cut) {
    const auto c = run({text.substr(0, cut), text.substr(cut)});
    EXPECT_EQ(c.thinking, "Γ_f 0.65: glass < porcelain?") << "cut at " << cut;
    EXPECT_EQ(c.answer, "The cup is glass <b>.") << "cut at " << cut;
  }
  std::vector<std::string> bytes;
  for (char ch : text) bytes.emplace_back(1, ch);
  const auto c = run(bytes);
  EXPECT_EQ(c.thinking, "Γ_f 0.65: glass < porcelain?");
  EXPECT_EQ(c.answer, "The cup is glass <b>.");
}

TEST(ThinkSplitter, TextWithoutTagsIsAllAnswer) {
  const auto c = run({"no tags ", "here <", "3"});
  EXPECT_EQ(c.answer, "no tags here <3");
  EXPECT_TRUE(c.thinking.empty());
}

TEST(ThinkSplitter, UnterminatedThinkingStaysThinkingAndAPartialTagIsFlushedAtTheEnd) {
  auto c = run({"<think>still weighing"});
  EXPECT_EQ(c.thinking, "still weighing");
  EXPECT_TRUE(c.answer.empty());
  c = run({"answer <thi"});
  EXPECT_EQ(c.answer, "answer <thi");
}

}  // namespace
