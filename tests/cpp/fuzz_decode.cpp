// libFuzzer target: decode_wire, visit_payload and FrameReceiver on arbitrary bytes; accepted frames must re-encode.
//
// Each input is used three ways: (1) as one whole wire frame, (2) as a byte stream through a
// FrameReceiver, (3) as a raw frame body (header + payload) that gets a correct CRC and COBS before
// decoding, so the payload decoders are reached even though random bytes almost never pass the CRC.
// Any accepted frame whose re-encoding differs from its input bytes aborts. Counts print at exit.
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame.h"

using namespace jamrig::proto;

namespace {

unsigned long long g_inputs, g_wire_tried, g_wire_ok, g_stream_frames, g_stream_ok, g_body_tried, g_body_ok;

struct Reencode {
  uint8_t seq;
  const uint8_t* expect;
  size_t expect_n;
  template <class M>
  void operator()(const M& m) {
    uint8_t wire[kMaxWire];
    size_t n = encode_message(m, seq, wire);
    if (n != expect_n || memcmp(wire, expect, n) != 0) {
      fprintf(stderr, "FATAL: accepted frame re-encodes differently (%zu vs %zu bytes)\n", n, expect_n);
      abort();
    }
  }
};

// Checks a decoded view; expect/expect_n is the wire frame it came from (with its 0x00).
bool check_view(const FrameView& v, const uint8_t* expect, size_t expect_n) {
  if (v.payload_len > kMaxPayload) abort();
  Reencode r{v.seq, expect, expect_n};
  DecodeError e = visit_payload(v.msg_id, v.payload, v.payload_len, r);
  if (e == DecodeError::ok && message_name(v.msg_id) == nullptr) abort();
  return e == DecodeError::ok;
}

void report() {
  fprintf(stderr,
          "fuzz_decode: inputs=%llu wire_frames_tried=%llu wire_accepted=%llu stream_frames=%llu "
          "stream_accepted=%llu body_frames_tried=%llu body_accepted=%llu frames_tried_total=%llu\n",
          g_inputs, g_wire_tried, g_wire_ok, g_stream_frames, g_stream_ok, g_body_tried, g_body_ok,
          g_wire_tried + g_stream_frames + g_body_tried);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  atexit(report);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  ++g_inputs;
  // (1) one whole wire frame; the output buffer is exactly as large as the input requires
  {
    ++g_wire_tried;
    uint8_t* buf = static_cast<uint8_t*>(malloc(size ? size : 1));
    FrameView v{};
    if (decode_wire(data, size, buf, v) == DecodeError::ok) {
      if (v.payload < buf || v.payload + v.payload_len > buf + size) abort();
      if (check_view(v, data, size)) ++g_wire_ok;
    }
    free(buf);
  }
  // (2) a stream: every delimiter gives one result; frames must re-encode to the bytes since the last 0x00
  {
    FrameReceiver rx;
    size_t start = 0;
    for (size_t i = 0; i < size; ++i) {
      FrameReceiver::Result r = rx.push(data[i]);
      if (data[i] != 0) {
        if (r != FrameReceiver::Result::none) abort();
        continue;
      }
      if (r == FrameReceiver::Result::none) abort();
      ++g_stream_frames;
      if (r == FrameReceiver::Result::frame && check_view(rx.frame(), data + start, i + 1 - start)) ++g_stream_ok;
      start = i + 1;
    }
  }
  // (3) a raw body with a correct CRC: only version, id and length can reject it
  if (size >= kHeaderBytes && size <= kHeaderBytes + kMaxPayload) {
    ++g_body_tried;
    uint8_t raw[kMaxFrame], wire[kMaxWire], buf[kMaxWire];
    memcpy(raw, data, size);
    uint16_t crc = crc16_ccitt_false(raw, size);
    raw[size] = uint8_t(crc);
    raw[size + 1] = uint8_t(crc >> 8);
    size_t w = cobs_encode(raw, size + 2, wire);
    wire[w++] = 0;
    if (w > kMaxWire) abort();
    FrameView v{};
    DecodeError e = decode_wire(wire, w, buf, v);
    if ((e == DecodeError::ok) != (data[0] == kProtocolVersion)) abort();
    if (e == DecodeError::ok && check_view(v, wire, w)) ++g_body_ok;
  }
  return 0;
}
