// outbound_queue: delivery order, the eviction policy (bulk, then normal, never must_deliver),
// byte and count limits, oversized messages, the sticky overflow, counters, empty-queue misuse, and
// a randomised comparison with a straightforward model of the documented policy.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "llmaterial/daemon/outbound_queue.hpp"

using namespace llmaterial::daemon;

namespace {

std::vector<std::string> drain(outbound_queue& q) {
  std::vector<std::string> out;
  while (!q.empty()) out.push_back(q.take());
  return out;
}

using strings = std::vector<std::string>;

}  // namespace

TEST(OutboundQueue, DeliversInPushOrderAcrossPriorities) {
  outbound_queue q;
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.push("m1", msg_priority::bulk), 0u);
  EXPECT_EQ(q.push("p1", msg_priority::normal), 0u);
  EXPECT_EQ(q.push("r1", msg_priority::must_deliver), 0u);
  EXPECT_EQ(q.push("t1", msg_priority::normal), 0u);
  EXPECT_EQ(q.push("m2", msg_priority::bulk), 0u);
  EXPECT_EQ(q.size(), 5u);
  EXPECT_EQ(q.bytes(), 10u);
  EXPECT_EQ(q.front(), "m1");
  q.pop();
  EXPECT_EQ(q.front(), "p1");
  EXPECT_EQ(q.size(), 4u);
  EXPECT_EQ(q.bytes(), 8u);
  EXPECT_EQ(drain(q), (strings{"p1", "r1", "t1", "m2"}));
  EXPECT_EQ(q.bytes(), 0u);
  EXPECT_EQ(q.dropped_total(), 0u);
}

TEST(OutboundQueue, DropsOldestBulkBeforeAnyNormal) {
  outbound_queue q({.max_bytes = 1000, .max_messages = 4});
  q.push("p1", msg_priority::normal);
  q.push("m1", msg_priority::bulk);
  q.push("p2", msg_priority::normal);
  q.push("m2", msg_priority::bulk);
  EXPECT_EQ(q.push("p3", msg_priority::normal), 1u);  // m1 goes, not p1
  EXPECT_EQ(q.push("p4", msg_priority::normal), 1u);  // m2 goes
  EXPECT_EQ(drain(q), (strings{"p1", "p2", "p3", "p4"}));
  EXPECT_EQ(q.dropped_total(), 2u);
}

TEST(OutboundQueue, NewBulkIsItselfDroppedWhenItIsTheOnlyBulk) {
  outbound_queue q({.max_bytes = 1000, .max_messages = 2});
  q.push("p1", msg_priority::normal);
  q.push("p2", msg_priority::normal);
  EXPECT_EQ(q.push("m1", msg_priority::bulk), 1u);
  EXPECT_EQ(drain(q), (strings{"p1", "p2"}));
}

TEST(OutboundQueue, DropsOldestNormalWhenNoBulk) {
  outbound_queue q({.max_bytes = 1000, .max_messages = 3});
  q.push("p1", msg_priority::normal);
  q.push("r1", msg_priority::must_deliver);
  q.push("p2", msg_priority::normal);
  EXPECT_EQ(q.push("p3", msg_priority::normal), 1u);
  EXPECT_EQ(drain(q), (strings{"r1", "p2", "p3"}));
}

TEST(OutboundQueue, KeepsNewestHeatmaps) {
  outbound_queue q({.max_bytes = 1000, .max_messages = 2});
  for (int i = 1; i <= 5; ++i) q.push("m" + std::to_string(i), msg_priority::bulk);
  EXPECT_EQ(drain(q), (strings{"m4", "m5"}));
  EXPECT_EQ(q.dropped_total(), 3u);
}

TEST(OutboundQueue, NeverDropsMustDeliver) {
  outbound_queue q({.max_bytes = 1000, .max_messages = 2});
  q.push("m1", msg_priority::bulk);
  q.push("p1", msg_priority::normal);
  EXPECT_EQ(q.push("r1", msg_priority::must_deliver), 1u);  // m1
  EXPECT_EQ(q.push("r2", msg_priority::must_deliver), 1u);  // p1
  EXPECT_EQ(q.push("r3", msg_priority::must_deliver), 0u);  // over the cap, but nothing may go
  EXPECT_EQ(q.push("p2", msg_priority::normal), 1u);        // the newcomer is the only droppable
  EXPECT_EQ(q.size(), 3u);
  EXPECT_FALSE(q.overflowed());
  EXPECT_EQ(drain(q), (strings{"r1", "r2", "r3"}));
}

TEST(OutboundQueue, KeepsWithinByteBudget) {
  outbound_queue q({.max_bytes = 10, .max_messages = 100});
  q.push("aaaa", msg_priority::bulk);    // 4
  q.push("bbbb", msg_priority::normal);  // 8
  q.push("cc", msg_priority::bulk);      // 10: exactly the budget is fine
  EXPECT_EQ(q.bytes(), 10u);
  EXPECT_EQ(q.size(), 3u);
  EXPECT_EQ(q.push("ddddd", msg_priority::normal), 2u);  // 15 → drop aaaa (11) → drop cc (9)
  EXPECT_EQ(q.bytes(), 9u);
  EXPECT_EQ(q.dropped_bytes_total(), 6u);
  EXPECT_EQ(drain(q), (strings{"bbbb", "ddddd"}));
}

TEST(OutboundQueue, KeepsWithinMessageCap) {
  outbound_queue q({.max_bytes = 1 << 20, .max_messages = 3});
  for (int i = 0; i < 10; ++i) {
    q.push("p" + std::to_string(i), msg_priority::normal);
    EXPECT_LE(q.size(), 3u);
  }
  EXPECT_EQ(q.dropped_total(), 7u);
  EXPECT_EQ(drain(q), (strings{"p7", "p8", "p9"}));
}

TEST(OutboundQueue, RefusesDroppableLargerThanBudgetWithoutEvicting) {
  outbound_queue q({.max_bytes = 8, .max_messages = 10});
  q.push("m1", msg_priority::bulk);
  q.push("p1", msg_priority::normal);
  EXPECT_EQ(q.push(std::string(9, 'M'), msg_priority::bulk), 1u);
  EXPECT_EQ(q.push(std::string(9, 'P'), msg_priority::normal), 1u);
  EXPECT_EQ(q.dropped_total(), 2u);
  EXPECT_EQ(q.dropped_bytes_total(), 18u);
  EXPECT_EQ(q.bytes(), 4u);
  EXPECT_EQ(drain(q), (strings{"m1", "p1"}));
}

TEST(OutboundQueue, KeepsMustDeliverLargerThanBudget) {
  outbound_queue q({.max_bytes = 8, .max_messages = 10});
  q.push("m1", msg_priority::bulk);
  q.push("p1", msg_priority::normal);
  const std::string big(20, 'R');
  EXPECT_EQ(q.push(big, msg_priority::must_deliver), 2u);  // evicts both droppables, still over
  EXPECT_EQ(q.bytes(), 20u);
  EXPECT_FALSE(q.overflowed());  // 20 ≤ 4 × 8
  EXPECT_EQ(q.push("p2", msg_priority::normal), 1u);
  EXPECT_EQ(drain(q), (strings{big}));
  EXPECT_EQ(q.push("p3", msg_priority::normal), 0u);  // room again once delivered
  EXPECT_EQ(drain(q), (strings{"p3"}));
}

TEST(OutboundQueue, OverflowsWhenMustDeliverPassHardByteCap) {
  outbound_queue q({.max_bytes = 10, .max_messages = 100});
  for (int i = 0; i < 4; ++i) q.push("rrrrrrrrrr", msg_priority::must_deliver);  // 40 = 4 × 10
  EXPECT_FALSE(q.overflowed());
  q.push("r", msg_priority::must_deliver);  // 41
  EXPECT_TRUE(q.overflowed());
  const std::size_t before = q.size();
  EXPECT_EQ(q.push("late", msg_priority::must_deliver), 1u);  // a dead queue grows no more
  EXPECT_EQ(q.size(), before);
  EXPECT_EQ(q.dropped_total(), 1u);
  drain(q);
  EXPECT_TRUE(q.overflowed());  // sticky
}

TEST(OutboundQueue, OverflowsWhenMustDeliverPassHardCountCap) {
  outbound_queue q({.max_bytes = 1 << 20, .max_messages = 2, .hard_cap_factor = 3});
  for (int i = 0; i < 6; ++i) q.push("r", msg_priority::must_deliver);
  EXPECT_FALSE(q.overflowed());
  q.push("r", msg_priority::must_deliver);
  EXPECT_TRUE(q.overflowed());
}

TEST(OutboundQueue, DroppablesDoNotCountTowardsOverflow) {
  outbound_queue q({.max_bytes = 10, .max_messages = 2});
  for (int i = 0; i < 1000; ++i) {
    q.push("mmmmmmmmmm", msg_priority::bulk);
    q.push("pppppppppp", msg_priority::normal);
  }
  EXPECT_FALSE(q.overflowed());
  EXPECT_LE(q.bytes(), 10u);
  EXPECT_EQ(q.dropped_total(), 1999u);
}

TEST(OutboundQueue, TakeReturnsTextThatSurvivesLaterPushes) {
  outbound_queue q({.max_bytes = 4, .max_messages = 1});
  q.push("m1", msg_priority::bulk);
  const std::string in_flight = q.take();  // what the daemon hands to async_write
  q.push("m2", msg_priority::bulk);
  q.push("m3", msg_priority::bulk);  // evicts m2
  EXPECT_EQ(in_flight, "m1");
  EXPECT_EQ(drain(q), (strings{"m3"}));
}

TEST(OutboundQueueDeathTest, EmptyQueueMisuseAsserts) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  outbound_queue q;
  EXPECT_DEBUG_DEATH(q.pop(), "empty queue");
  EXPECT_DEBUG_DEATH((void)q.front(), "empty queue");
  EXPECT_DEBUG_DEATH((void)q.take(), "empty queue");
#ifdef NDEBUG
  EXPECT_EQ(q.front(), "");
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.bytes(), 0u);
#endif
}

// The documented policy written the obvious way (linear scans), compared step by step.
TEST(OutboundQueue, MatchesReferenceModelOnRandomTraffic) {
  struct model_msg {
    std::string text;
    msg_priority p;
  };
  struct model {
    outbound_limits limits;
    std::vector<model_msg> msgs;  // push order
    std::size_t dropped = 0;
    bool overflowed = false;

    std::size_t bytes() const {
      std::size_t n = 0;
      for (const auto& m : msgs) n += m.text.size();
      return n;
    }
    std::size_t push(const std::string& text, msg_priority p) {
      if (overflowed || (p != msg_priority::must_deliver && text.size() > limits.max_bytes)) {
        ++dropped;
        return 1;
      }
      msgs.push_back({text, p});
      std::size_t n = 0;
      while (bytes() > limits.max_bytes || msgs.size() > limits.max_messages) {
        auto victim = msgs.end();
        for (msg_priority want : {msg_priority::bulk, msg_priority::normal}) {
          for (auto it = msgs.begin(); it != msgs.end() && victim == msgs.end(); ++it) {
            if (it->p == want) victim = it;
          }
        }
        if (victim == msgs.end()) break;
        msgs.erase(victim);
        ++n;
      }
      std::size_t must_bytes = 0, must_count = 0;
      for (const auto& m : msgs) {
        if (m.p == msg_priority::must_deliver) {
          must_bytes += m.text.size();
          ++must_count;
        }
      }
      if (must_bytes > limits.hard_cap_factor * limits.max_bytes ||
          must_count > limits.hard_cap_factor * limits.max_messages) {
        overflowed = true;
      }
      dropped += n;
      return n;
    }
  };

  std::size_t seeds_overflowed = 0, total_dropped = 0;
  for (std::uint32_t seed = 1; seed <= 20; ++seed) {
    std::mt19937 rng(seed);
    const outbound_limits limits{.max_bytes = 50 + rng() % 200, .max_messages = 2 + rng() % 10, .hard_cap_factor = 4};
    outbound_queue q(limits);
    model m{limits, {}, 0, false};
    const auto push_share = 6 + rng() % 5;  // of 10 steps; the rest deliver — slow clients overflow
    int counter = 0;
    for (int step = 0; step < 2000; ++step) {
      const auto op = rng() % 10;
      if (op < push_share) {
        const auto kind = rng() % 10;
        const msg_priority p = kind < 5   ? msg_priority::bulk
                               : kind < 9 ? msg_priority::normal
                                          : msg_priority::must_deliver;
        const std::string text = std::to_string(counter++) + std::string(rng() % 80, 'x');
        ASSERT_EQ(q.push(text, p), m.push(text, p)) << "seed " << seed << " step " << step;
      } else if (!m.msgs.empty()) {
        ASSERT_EQ(q.front(), m.msgs.front().text) << "seed " << seed << " step " << step;
        q.pop();
        m.msgs.erase(m.msgs.begin());
      }
      ASSERT_EQ(q.size(), m.msgs.size());
      ASSERT_EQ(q.bytes(), m.bytes());
      ASSERT_EQ(q.dropped_total(), m.dropped);
      ASSERT_EQ(q.overflowed(), m.overflowed);
    }
    seeds_overflowed += q.overflowed() ? 1 : 0;
    total_dropped += q.dropped_total();
  }
  // The traffic must exercise eviction, overflow, and runs that never overflow.
  EXPECT_GT(total_dropped, 1000u);
  EXPECT_GT(seeds_overflowed, 0u);
  EXPECT_LT(seeds_overflowed, 20u);
}
