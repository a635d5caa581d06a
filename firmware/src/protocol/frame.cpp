// Frame codec of the jamrig wire protocol: CRC, COBS, frame encode/decode, stream receiver.
#include "frame.h"

namespace jamrig {
namespace proto {

uint16_t crc16_ccitt_false(const uint8_t* data, size_t n, uint16_t crc) {
  for (size_t i = 0; i < n; ++i) {
    uint8_t x = uint8_t((crc >> 8) ^ data[i]);
    x = uint8_t(x ^ (x >> 4));
    crc = uint16_t((crc << 8) ^ (uint16_t(x) << 12) ^ (uint16_t(x) << 5) ^ uint16_t(x));
  }
  return crc;
}

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  size_t code_at = 0, o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = in[i];
      if (++code == 0xFF) {
        out[code_at] = code;
        code_at = o++;
        code = 1;
      }
    }
  }
  out[code_at] = code;
  return o;
}

bool cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t* out_n) {
  size_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = in[i++];
    if (code == 0) return false;
    if (i + code - 1 > n) return false;
    for (uint8_t k = 1; k < code; ++k) {
      if (in[i] == 0) return false;
      out[o++] = in[i++];
    }
    if (code != 0xFF && i < n) out[o++] = 0;
  }
  *out_n = o;
  return true;
}

size_t finish_frame(uint8_t* raw, size_t n, uint8_t msg_id, uint8_t seq, uint8_t* wire) {
  raw[0] = kProtocolVersion;
  raw[1] = msg_id;
  raw[2] = seq;
  size_t len = kHeaderBytes + n;
  uint16_t crc = crc16_ccitt_false(raw, len);
  raw[len++] = uint8_t(crc);
  raw[len++] = uint8_t(crc >> 8);
  size_t w = cobs_encode(raw, len, wire);
  wire[w++] = 0;
  return w;
}

size_t encode_frame(uint8_t msg_id, uint8_t seq, const uint8_t* payload, size_t n, uint8_t* wire) {
  if (n > kMaxPayload) return 0;
  uint8_t raw[kMaxFrame];
  for (size_t i = 0; i < n; ++i) raw[kHeaderBytes + i] = payload[i];
  return finish_frame(raw, n, msg_id, seq, wire);
}

DecodeError decode_body(const uint8_t* enc, size_t n, uint8_t* buf, FrameView& out) {
  if (n == 0) return DecodeError::empty;
  if (n > kMaxWire - 1) return DecodeError::oversized;
  size_t len = 0;
  if (!cobs_decode(enc, n, buf, &len)) return DecodeError::bad_cobs;
  if (len < kHeaderBytes + kCrcBytes) return DecodeError::truncated;
  uint16_t crc = uint16_t(buf[len - 2] | (uint16_t(buf[len - 1]) << 8));
  if (crc16_ccitt_false(buf, len - 2) != crc) return DecodeError::bad_crc;
  out.crc = crc;
  if (buf[0] != kProtocolVersion) return DecodeError::wrong_version;
  out.msg_id = buf[1];
  out.seq = buf[2];
  out.payload = buf + kHeaderBytes;
  out.payload_len = len - kHeaderBytes - kCrcBytes;
  return DecodeError::ok;
}

DecodeError decode_wire(const uint8_t* wire, size_t n, uint8_t* buf, FrameView& out) {
  if (n == 0 || wire[n - 1] != 0) return DecodeError::truncated;
  for (size_t i = 0; i + 1 < n; ++i)
    if (wire[i] == 0) return DecodeError::bad_cobs;
  return decode_body(wire, n - 1, buf, out);
}

FrameReceiver::Result FrameReceiver::push(uint8_t byte) {
  if (byte != 0) {
    if (overflow_) return Result::none;
    if (len_ >= kMaxWire - 1) {
      overflow_ = true;
      len_ = 0;
      return Result::none;
    }
    buf_[len_++] = byte;
    return Result::none;
  }
  size_t n = len_;
  bool over = overflow_;
  len_ = 0;
  overflow_ = false;
  error_ = over ? DecodeError::oversized : decode_body(buf_, n, buf_, frame_);
  return error_ == DecodeError::ok ? Result::frame : Result::error;
}

}  // namespace proto
}  // namespace jamrig
