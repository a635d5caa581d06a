// GoogleTest suite of the C++ frame codec: golden vectors, byte mutations, CRC/COBS and the stream receiver.
#include <gtest/gtest.h>
#include <stdio.h>
#include <string.h>

#include <algorithm>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "frame.h"
#include "vectors.h"

namespace jt {
// Short gtest names for parameters instead of a byte dump.
void PrintTo(const Vector& v, std::ostream* os) { *os << v.name << " " << to_hex(v.wire); }
}  // namespace jt

using namespace jamrig::proto;
using jt::Decoded;
using jt::Vector;

namespace jamrig {
namespace proto {
size_t cxx11_reencode(const FrameView& view, unsigned long* fields);
}
}  // namespace jamrig

namespace {

std::string g_vectors_dir = JAMRIG_VECTORS_DIR;

const std::vector<Vector>& all_vectors() {
  static std::vector<Vector> v = jt::load_vectors(g_vectors_dir);
  return v;
}

std::vector<Vector> select(bool valid) {
  std::vector<Vector> out;
  for (const Vector& v : all_vectors())
    if (v.valid == valid) out.push_back(v);
  return out;
}

std::string param_name(const testing::TestParamInfo<Vector>& info) {
  std::string s = info.param.name;
  for (char& c : s)
    if (!isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

// Positions of the COBS code bytes of a wire frame (the delimiter excluded).
std::vector<bool> code_positions(const std::vector<uint8_t>& wire) {
  std::vector<bool> code(wire.size(), false);
  size_t i = 0;
  while (i + 1 < wire.size()) {
    code[i] = true;
    i += wire[i];
  }
  return code;
}

// -------------------------------------------------------------------------------------- vectors

TEST(Vectors, SetCoversEveryMessageAndEveryError) {
  std::set<std::string> messages, errors;
  for (const Vector& v : all_vectors()) (v.valid ? messages : errors).insert(v.valid ? v.message : v.error);
  for (unsigned id = 0; id < 256; ++id) {
    const char* name = message_name(uint8_t(id));
    if (name) {
      EXPECT_TRUE(messages.count(name)) << "no valid vector for " << name;
    }
  }
  for (unsigned e = 1; e <= unsigned(DecodeError::bad_length); ++e) {
    std::string name = decode_error_name(DecodeError(e));
    EXPECT_TRUE(errors.count(name)) << "no invalid vector for " << name;
  }
}

class ValidVector : public testing::TestWithParam<Vector> {};

TEST_P(ValidVector, DecodesToTheJsonFieldsAndReencodesIdentically) {
  const Vector& v = GetParam();
  ASSERT_EQ(v.wire.back(), 0) << "wire frame must end in its 0x00 delimiter";
  Decoded d = jt::decode(v.wire);
  ASSERT_EQ(decode_error_name(d.error), std::string("ok"));
  EXPECT_EQ(d.message, v.message);
  EXPECT_EQ(int(d.seq), v.seq);
  EXPECT_EQ(d.fields.size(), v.fields.size()) << "decoded: " << jt::describe(d.fields)
                                               << "\njson:    " << jt::describe(v.fields);
  for (const auto& kv : v.fields) {
    auto it = d.fields.find(kv.first);
    if (it == d.fields.end()) {
      ADD_FAILURE() << "field " << kv.first << " missing from the decoded message";
    } else {
      EXPECT_EQ(it->second.str(), kv.second.str()) << "field " << kv.first;
    }
  }
  EXPECT_EQ(jt::to_hex(d.reencoded), jt::to_hex(v.wire)) << "re-encoding differs";
}

TEST_P(ValidVector, Cxx11TemplatesAgree) {
  const Vector& v = GetParam();
  std::vector<uint8_t> buf(v.wire.size());
  FrameView view{};
  ASSERT_EQ(decode_wire(v.wire.data(), v.wire.size(), buf.data(), view), DecodeError::ok);
  EXPECT_LE(view.payload_len, kMaxPayload);
  unsigned long fields = 0;
  EXPECT_EQ(cxx11_reencode(view, &fields), v.wire.size());
}

TEST_P(ValidVector, ReceiverByteByByteGivesTheSameFrame) {
  const Vector& v = GetParam();
  FrameReceiver rx;
  for (size_t i = 0; i + 1 < v.wire.size(); ++i) ASSERT_EQ(rx.push(v.wire[i]), FrameReceiver::Result::none);
  ASSERT_EQ(rx.push(0), FrameReceiver::Result::frame);
  Decoded d = jt::decode_view(rx.frame());
  EXPECT_TRUE(d.same_result(jt::decode(v.wire)));
  EXPECT_EQ(d.reencoded, v.wire);
}

// Every single-byte change (all 255 xor values at every position) must be rejected or decode to
// something else; a change of a data byte (not a COBS code byte) must always be rejected (CRC).
TEST_P(ValidVector, EverySingleByteMutationIsRejectedOrChangesTheResult) {
  const Vector& v = GetParam();
  const Decoded orig = jt::decode(v.wire);
  ASSERT_EQ(orig.error, DecodeError::ok);
  const std::vector<bool> code = code_positions(v.wire);
  size_t accepted = 0, tried = 0;
  for (size_t pos = 0; pos < v.wire.size(); ++pos) {
    for (unsigned x = 1; x < 256; ++x) {
      std::vector<uint8_t> w = v.wire;
      w[pos] ^= uint8_t(x);
      Decoded d = jt::decode(w);
      ++tried;
      if (d.error != DecodeError::ok) continue;
      ++accepted;
      EXPECT_TRUE(code[pos]) << "data byte " << pos << " ^ 0x" << std::hex << x << " was accepted";
      EXPECT_FALSE(d.same_result(orig)) << "byte " << pos << " ^ " << x << " decodes to the original";
      EXPECT_EQ(d.reencoded, w) << "accepted mutation does not re-encode to itself";
    }
  }
  EXPECT_EQ(accepted, 0u) << accepted << " of " << tried << " mutations accepted";
}

INSTANTIATE_TEST_SUITE_P(Golden, ValidVector, testing::ValuesIn(select(true)), param_name);

class InvalidVector : public testing::TestWithParam<Vector> {};

TEST_P(InvalidVector, FailsWithTheNamedError) {
  const Vector& v = GetParam();
  Decoded d = jt::decode(v.wire);
  EXPECT_EQ(decode_error_name(d.error), v.error);
}

TEST_P(InvalidVector, ReceiverReportsTheSameError) {
  const Vector& v = GetParam();
  size_t zeros = 0;
  for (uint8_t b : v.wire) zeros += b == 0;
  FrameReceiver rx;
  std::vector<std::string> results;
  for (uint8_t b : v.wire) {
    FrameReceiver::Result r = rx.push(b);
    if (r == FrameReceiver::Result::frame) {
      Decoded d = jt::decode_view(rx.frame());
      results.push_back(decode_error_name(d.error));
    } else if (r == FrameReceiver::Result::error) {
      results.push_back(decode_error_name(rx.error()));
    }
  }
  ASSERT_EQ(results.size(), zeros);
  if (zeros == 1 && v.wire.back() == 0) {
    EXPECT_EQ(results[0], v.error);
  } else {
    for (const std::string& r : results) EXPECT_NE(r, "ok");  // zero inside or no delimiter
  }
}

INSTANTIATE_TEST_SUITE_P(Golden, InvalidVector, testing::ValuesIn(select(false)), param_name);

// ------------------------------------------------------------------------------------ CRC, COBS

TEST(Crc, CheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(crc16_ccitt_false(reinterpret_cast<const uint8_t*>(s), 9), 0x29B1);
  EXPECT_EQ(crc16_ccitt_false(nullptr, 0), 0xFFFF);
  uint16_t part = crc16_ccitt_false(reinterpret_cast<const uint8_t*>(s), 4);
  EXPECT_EQ(crc16_ccitt_false(reinterpret_cast<const uint8_t*>(s) + 4, 5, part), 0x29B1);
}

TEST(Cobs, RoundTripsAndNeverEmitsZero) {
  std::mt19937 rng(1);
  for (size_t n = 0; n <= 600; ++n) {
    for (int density = 0; density < 3; ++density) {
      std::vector<uint8_t> in(n);
      for (uint8_t& b : in) b = density == 0 ? uint8_t(1 + rng() % 255) : (rng() % (density * 3) ? uint8_t(rng()) : 0);
      std::vector<uint8_t> enc(n + n / 254 + 2, 0xAA), dec(enc.size());
      size_t m = cobs_encode(in.data(), n, enc.data());
      ASSERT_LE(m, n + n / 254 + 1);
      for (size_t i = 0; i < m; ++i) ASSERT_NE(enc[i], 0) << "n=" << n;
      size_t k = 0;
      ASSERT_TRUE(cobs_decode(enc.data(), m, dec.data(), &k));
      ASSERT_EQ(k, n);
      ASSERT_TRUE(std::equal(in.begin(), in.end(), dec.begin()));
    }
  }
}

TEST(Cobs, KnownEncodings) {
  const uint8_t in1[] = {0x00};
  const uint8_t in2[] = {0x11, 0x22, 0x00, 0x33};
  uint8_t out[8];
  ASSERT_EQ(cobs_encode(in1, 1, out), 2u);
  EXPECT_EQ(out[0], 0x01);
  EXPECT_EQ(out[1], 0x01);
  ASSERT_EQ(cobs_encode(in2, 4, out), 5u);
  const uint8_t want[] = {0x03, 0x11, 0x22, 0x02, 0x33};
  EXPECT_EQ(memcmp(out, want, 5), 0);
  ASSERT_EQ(cobs_encode(nullptr, 0, out), 1u);
  EXPECT_EQ(out[0], 0x01);
}

TEST(Cobs, RejectsBadCodes) {
  uint8_t out[16];
  size_t n = 0;
  const uint8_t past_end[] = {0x05, 0x11, 0x22};
  const uint8_t zero_inside[] = {0x03, 0x11, 0x00};
  const uint8_t zero_code[] = {0x00};
  EXPECT_FALSE(cobs_decode(past_end, 3, out, &n));
  EXPECT_FALSE(cobs_decode(zero_inside, 3, out, &n));
  EXPECT_FALSE(cobs_decode(zero_code, 1, out, &n));
}

TEST(Frame, SizeLimits) {
  EXPECT_EQ(kHeaderBytes, 3u);
  EXPECT_EQ(kMaxPayload, 120u);
  EXPECT_EQ(kMaxFrame, 125u);
  EXPECT_EQ(kMaxWire, 127u);
  uint8_t payload[kMaxPayload + 1], wire[kMaxWire], buf[kMaxWire];
  for (size_t i = 0; i < sizeof payload; ++i) payload[i] = uint8_t(i * 7 + 1);
  EXPECT_EQ(encode_frame(0x90, 1, payload, kMaxPayload + 1, wire), 0u);
  for (size_t n = 0; n <= kMaxPayload; ++n) {
    size_t w = encode_frame(0x90, uint8_t(n), payload, n, wire);
    ASSERT_GT(w, 0u);
    ASSERT_LE(w, kMaxWire);
    FrameView view{};
    ASSERT_EQ(decode_wire(wire, w, buf, view), DecodeError::ok);
    EXPECT_EQ(view.msg_id, 0x90);
    EXPECT_EQ(view.seq, uint8_t(n));
    ASSERT_EQ(view.payload_len, n);
    EXPECT_EQ(memcmp(view.payload, payload, n), 0);
  }
}

TEST(Frame, DecodeOrderIsSizeCobsLengthCrcVersion) {
  uint8_t buf[512];
  FrameView view{};
  std::vector<uint8_t> big(200, 0x01);  // 200 COBS code bytes: oversized wins over everything else
  big.push_back(0);
  EXPECT_EQ(decode_wire(big.data(), big.size(), buf, view), DecodeError::oversized);
  const uint8_t bad_cobs_short[] = {0x09, 0x01, 0x00};  // bad COBS wins over truncated
  EXPECT_EQ(decode_wire(bad_cobs_short, 3, buf, view), DecodeError::bad_cobs);
  const uint8_t v2_bad_crc[] = {0x06, 0x02, 0x0b, 0x07, 0xAA, 0xAA, 0x00};  // CRC before version
  EXPECT_EQ(decode_wire(v2_bad_crc, 7, buf, view), DecodeError::bad_crc);
  EXPECT_EQ(decode_wire(nullptr, 0, buf, view), DecodeError::truncated);
}

// ------------------------------------------------------------------------------ FrameReceiver

struct Event {
  FrameReceiver::Result kind;
  std::string error;  // decode_error_name, "ok" for frames
  Decoded frame;
};

std::vector<Event> feed(FrameReceiver& rx, const std::vector<uint8_t>& bytes) {
  std::vector<Event> out;
  for (uint8_t b : bytes) {
    FrameReceiver::Result r = rx.push(b);
    if (r == FrameReceiver::Result::none) continue;
    Event e;
    e.kind = r;
    if (r == FrameReceiver::Result::frame) {
      e.frame = jt::decode_view(rx.frame());
      e.error = decode_error_name(e.frame.error);
    } else {
      e.error = decode_error_name(rx.error());
    }
    out.push_back(e);
  }
  return out;
}

std::vector<uint8_t> concat_valid() {
  std::vector<uint8_t> s;
  for (const Vector& v : select(true)) s.insert(s.end(), v.wire.begin(), v.wire.end());
  return s;
}

void expect_all_valid(const std::vector<Event>& ev) {
  std::vector<Vector> valid = select(true);
  ASSERT_EQ(ev.size(), valid.size());
  for (size_t i = 0; i < ev.size(); ++i) {
    EXPECT_EQ(ev[i].kind, FrameReceiver::Result::frame) << valid[i].name;
    EXPECT_EQ(ev[i].frame.reencoded, valid[i].wire) << valid[i].name;
    EXPECT_EQ(ev[i].frame.message, valid[i].message);
  }
}

TEST(Receiver, BackToBackFrames) {
  FrameReceiver rx;
  expect_all_valid(feed(rx, concat_valid()));
  expect_all_valid(feed(rx, concat_valid()));  // the receiver is reusable without a reset
}

TEST(Receiver, ArbitraryChunkBoundariesGiveTheSameFrames) {
  const std::vector<uint8_t> stream = concat_valid();
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    FrameReceiver rx;
    std::vector<Event> all;
    size_t at = 0;
    while (at < stream.size()) {
      size_t n = std::min<size_t>(stream.size() - at, 1 + rng() % 200);
      std::vector<uint8_t> chunk(stream.begin() + long(at), stream.begin() + long(at + n));
      std::vector<Event> ev = feed(rx, chunk);
      // a chunk yields exactly one event per delimiter it contains
      size_t zeros = size_t(std::count(chunk.begin(), chunk.end(), 0));
      ASSERT_EQ(ev.size(), zeros);
      all.insert(all.end(), ev.begin(), ev.end());
      at += n;
    }
    expect_all_valid(all);
  }
}

TEST(Receiver, GarbageBeforeAndAfterIsDroppedAndFramesSurvive) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<uint8_t> s;
    size_t junk = 1 + rng() % 300;
    for (size_t i = 0; i < junk; ++i) s.push_back(uint8_t(1 + rng() % 255));
    s.push_back(0);  // the garbage ends at a delimiter
    std::vector<uint8_t> frames = concat_valid();
    s.insert(s.end(), frames.begin(), frames.end());
    for (size_t i = 0; i < 50; ++i) s.push_back(uint8_t(1 + rng() % 255));  // trailing garbage, no 0x00
    FrameReceiver rx;
    std::vector<Event> ev = feed(rx, s);
    ASSERT_EQ(ev.size(), select(true).size() + 1);
    EXPECT_NE(ev[0].error, "ok") << "random garbage accepted as a frame";
    if (junk > kMaxWire - 1) {
      EXPECT_EQ(ev[0].error, "oversized");
    }
    expect_all_valid(std::vector<Event>(ev.begin() + 1, ev.end()));
    // the trailing garbage is still pending; a delimiter flushes it as one error
    std::vector<Event> tail = feed(rx, {0});
    ASSERT_EQ(tail.size(), 1u);
    EXPECT_NE(tail[0].error, "ok");
  }
}

TEST(Receiver, OversizedRunsAreReportedOnceAndResync) {
  const Vector hb = select(true).front();
  for (size_t run : {size_t(kMaxWire - 1), size_t(kMaxWire), size_t(kMaxWire + 1), size_t(1000), size_t(5000)}) {
    FrameReceiver rx;
    std::vector<uint8_t> s(run, 0x01);  // 0x01 codes: valid COBS for a run of zeros
    s.push_back(0);
    s.insert(s.end(), hb.wire.begin(), hb.wire.end());
    std::vector<Event> ev = feed(rx, s);
    ASSERT_EQ(ev.size(), 2u) << run;
    if (run > kMaxWire - 1) {
      EXPECT_EQ(ev[0].error, "oversized") << run;
    } else {
      EXPECT_EQ(ev[0].error, "bad_crc") << run;  // 126 bytes fit; a run of zeros fails the CRC
    }
    EXPECT_EQ(ev[1].frame.reencoded, hb.wire);
  }
}

TEST(Receiver, EmptyFramesAndCorruptFrameBetweenGoodOnes) {
  std::vector<Vector> valid = select(true);
  std::vector<uint8_t> s = {0, 0};
  s.insert(s.end(), valid[10].wire.begin(), valid[10].wire.end());
  std::vector<uint8_t> bad = valid[11].wire;
  bad[2] ^= 0x10;
  s.insert(s.end(), bad.begin(), bad.end());
  s.insert(s.end(), valid[12].wire.begin(), valid[12].wire.end());
  FrameReceiver rx;
  std::vector<Event> ev = feed(rx, s);
  ASSERT_EQ(ev.size(), 5u);
  EXPECT_EQ(ev[0].error, "empty");
  EXPECT_EQ(ev[1].error, "empty");
  EXPECT_EQ(ev[2].frame.reencoded, valid[10].wire);
  EXPECT_EQ(ev[3].kind, FrameReceiver::Result::error);
  EXPECT_EQ(ev[4].frame.reencoded, valid[12].wire);
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i)
    if (strncmp(argv[i], "--vectors=", 10) == 0) g_vectors_dir = argv[i] + 10;
  try {
    all_vectors();
  } catch (const std::exception& e) {
    fprintf(stderr, "cannot load the golden vectors from %s: %s\n", g_vectors_dir.c_str(), e.what());
    return 2;
  }
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
