// Telemetry: schedule, SAMPLES batching (6 or 20 ms), consecutive counters, drop counting.
#include <gtest/gtest.h>

#include "../src/core/telemetry.h"
#include "fake_rig.h"

using namespace jamrig;
using namespace jamrig::core;
using namespace jamrig::test;

namespace {

proto::Sample sample_at(uint32_t t) {
  proto::Sample s{};
  s.t_us = t;
  return s;
}

// Every SAMPLES frame the rig received, in order.
std::vector<proto::Samples> batches(const Rig& r) {
  std::vector<proto::Samples> out;
  for (const Frame& f : r.of(proto::msg_id::SAMPLES)) out.push_back(f.as<proto::Samples>());
  return out;
}

}  // namespace

TEST(Telemetry, ScheduleIsDriftFree) {
  Telemetry t{};
  t.configure(300, 0);  // 3333.33 us
  int n = 0;
  for (uint32_t us = 0; us < 1000000; us += 100)
    if (t.due(us)) ++n;
  EXPECT_EQ(n, 300);
  t.configure(0, 0);
  EXPECT_FALSE(t.due(5000000));
}

TEST(Telemetry, BatchIsReadyWhenFullOrAfter20ms) {
  Telemetry t{};
  proto::Samples m;
  t.push(sample_at(0));
  EXPECT_FALSE(t.ready(19999, m));
  EXPECT_TRUE(t.ready(20000, m));
  EXPECT_EQ(m.samples_count, 1);
  for (uint32_t i = 1; i < 6; ++i) t.push(sample_at(i * 100));
  ASSERT_TRUE(t.ready(600, m));
  EXPECT_EQ(m.samples_count, 6);
  EXPECT_EQ(m.first_counter, 0u);
  t.pop(6);
  EXPECT_EQ(t.size(), 0);
}

TEST(Telemetry, ASampleNewerThanThePassIsNotOld) {
  // The sampling interrupt may take a sample after the control pass read the clock.
  Telemetry t{};
  t.push(sample_at(1000));
  EXPECT_EQ(t.batch(900), 0);
  EXPECT_EQ(t.batch(20999), 0);
  EXPECT_EQ(t.batch(21000), 1);
}

TEST(Telemetry, FullRingDropsNewSamplesAndSplitsBatchesAtTheGap) {
  Telemetry t{};
  for (uint32_t i = 0; i < Telemetry::kRing + 3; ++i) t.push(sample_at(i));
  EXPECT_EQ(t.dropped(), 3u);
  EXPECT_EQ(t.counter(), uint32_t(Telemetry::kRing + 3));
  proto::Samples m;
  // Drain all but two, then push: the new sample is number kRing + 3, after a gap of 3.
  ASSERT_TRUE(t.ready(100000, m));
  EXPECT_EQ(m.samples_count, 6);
  t.pop(uint8_t(Telemetry::kRing - 2));
  t.push(sample_at(500));
  ASSERT_TRUE(t.ready(0, m)) << "a gap after the batch sends it at once";
  EXPECT_EQ(m.samples_count, 2);
  EXPECT_EQ(m.first_counter, uint32_t(Telemetry::kRing - 2));
  EXPECT_EQ(m.dropped_total, 3u);
  t.pop(2);
  ASSERT_TRUE(t.ready(30000, m));
  EXPECT_EQ(m.first_counter, uint32_t(Telemetry::kRing + 3));
}

TEST(TelemetryOnTheLink, HundredHertzSendsPairsEvery20ms) {
  Rig r;
  r.run_ms(1000);
  std::vector<proto::Samples> b = batches(r);
  ASSERT_GE(b.size(), 45u);
  // The schedule runs from power-up (t = 0) while the first pass comes at 1 ms, so the first
  // batch is special; every later one holds the two samples of its 20 ms.
  uint32_t next = b[0].first_counter + b[0].samples_count;
  EXPECT_EQ(b[0].first_counter, 0u);
  for (size_t i = 1; i < b.size(); ++i) {
    const proto::Samples& s = b[i];
    EXPECT_EQ(s.first_counter, next);
    EXPECT_EQ(s.samples_count, 2);
    EXPECT_EQ(s.dropped_total, 0u);
    for (int i = 1; i < s.samples_count; ++i) EXPECT_EQ(s.samples[i].t_us - s.samples[i - 1].t_us, 10000u);
    next += s.samples_count;
  }
  EXPECT_TRUE(b[0].samples[0].flags & proto::flag::vent_open);
}

TEST(TelemetryOnTheLink, MaximumRateAt115200HasNoGaps) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.sample_rate_hz = 500;
  ASSERT_EQ(r.cmd(sc).id, proto::msg_id::ACK);
  size_t from = r.of(proto::msg_id::SAMPLES).size();
  r.cmd(run_cycle(test_cycle()));  // events and replies share the link
  for (int i = 0; i < 10; ++i) {
    r.run_ms(500);
    r.cmd(proto::GetStatus{});
  }
  std::vector<proto::Samples> b = batches(r);
  ASSERT_GT(b.size(), from + 300);
  uint32_t next = b[from].first_counter;
  uint32_t last_t = 0;
  for (size_t i = from; i < b.size(); ++i) {
    EXPECT_EQ(b[i].first_counter, next) << "batch " << i;
    EXPECT_EQ(b[i].dropped_total, 0u);
    for (int k = 0; k < b[i].samples_count; ++k) {
      if (last_t) {
        EXPECT_EQ(b[i].samples[k].t_us - last_t, 2000u);
      }
      last_t = b[i].samples[k].t_us;
    }
    next += b[i].samples_count;
  }
  EXPECT_EQ(r.status().samples_dropped, 0u);
}

TEST(TelemetryOnTheLink, BlockedLinkDropsAndCountsAndTheHostSeesTheGap) {
  Rig r;
  r.run_ms(100);
  r.hal.tx_blocked = true;
  r.run_ms(500);  // 50 samples, the ring keeps the first 14 of them
  r.hal.tx_blocked = false;
  r.run_ms(300);
  std::vector<proto::Samples> b = batches(r);
  uint32_t next = 0, gaps = 0, gap_size = 0;
  for (const proto::Samples& s : b) {
    if (s.first_counter != next) {
      ++gaps;
      gap_size += s.first_counter - next;
    }
    next = s.first_counter + s.samples_count;
  }
  EXPECT_EQ(gaps, 1u);
  EXPECT_EQ(gap_size, b.back().dropped_total);
  EXPECT_GE(gap_size, 30u);
  proto::Status st = r.status();
  EXPECT_EQ(st.samples_dropped, gap_size);
  EXPECT_EQ(st.samples_dropped, r.dev.samples_dropped());
}

TEST(TelemetryOnTheLink, RateZeroStops) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.sample_rate_hz = 0;
  r.cmd(sc);
  r.run_ms(50);
  size_t n = r.of(proto::msg_id::SAMPLES).size();
  r.run_ms(1000);
  EXPECT_EQ(r.of(proto::msg_id::SAMPLES).size(), n);
}
