// Frame codec of the jamrig wire protocol (protocol/SPEC.md): CRC-16/CCITT-FALSE, COBS, 0x00 delimiter.
// Portable C++11, no heap; shared by the firmware and the host-side native tests.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "messages_gen.h"

namespace jamrig {
namespace proto {

// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), a byte at a time.
uint16_t crc16_ccitt_false(const uint8_t* data, size_t n, uint16_t crc = kCrcInit);

// COBS-encodes n bytes into out (room for n + n / 254 + 1); returns the encoded length.
size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out);

// COBS-decodes n bytes (no delimiter) into out (may equal in); false on a bad code or a zero.
bool cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t* out_n);

// A decoded frame; payload points into the caller's buffer.
struct FrameView {
  uint8_t msg_id;
  uint8_t seq;
  const uint8_t* payload;
  size_t payload_len;
  uint16_t crc;  // the frame's CRC (duplicate detection keys on seq, id and CRC)
};

// A run of payload bytes (a frame's payload may come in pieces: see encode_gather).
struct Piece {
  const uint8_t* data;
  size_t n;
};

// Builds the wire frame (header, the pieces' bytes in order as the payload, CRC, COBS, 0x00) in
// one pass into wire (room for the payload + kHeaderBytes + kCrcBytes + 2); returns its length.
// The caller keeps the payload within kMaxPayload.
size_t encode_gather(uint8_t msg_id, uint8_t seq, const Piece* pieces, uint8_t n_pieces, uint8_t* wire);

// Frames n payload bytes (n <= kMaxPayload) into wire; returns the wire length.
size_t finish_frame(const uint8_t* payload, size_t n, uint8_t msg_id, uint8_t seq, uint8_t* wire);

// Builds the whole wire frame (ending in 0x00) into wire (room for kMaxWire); 0 if n > kMaxPayload.
size_t encode_frame(uint8_t msg_id, uint8_t seq, const uint8_t* payload, size_t n, uint8_t* wire);

// Packs a message and frames it; returns the wire length. kPayload bounds the payload (the
// message's largest by default; a caller that knows its array or text is shorter may pass less),
// so only this frame's bytes sit on the stack.
template <class M, size_t kPayload = M::kMaxSize>
size_t encode_message(const M& msg, uint8_t seq, uint8_t* wire) {
  uint8_t payload[kPayload > 0 ? kPayload : 1];
  size_t n = pack_payload(msg, payload);
  return finish_frame(kPayload > 0 ? payload : nullptr, n, M::kId, seq, wire);
}

// Decodes the COBS bytes between two delimiters into buf (room for n bytes; may equal enc).
// Checks size, COBS, length, CRC and version; the message id and payload length are checked
// by visit_payload().
DecodeError decode_body(const uint8_t* enc, size_t n, uint8_t* buf, FrameView& out);

// Decodes one whole wire frame that must end in its single 0x00 delimiter.
DecodeError decode_wire(const uint8_t* wire, size_t n, uint8_t* buf, FrameView& out);

// Collects bytes from a stream into frames, resynchronising at every 0x00. kCapacity is the
// longest wire frame it takes (delimiter included); a longer one is dropped as oversized. A
// device receives commands only: BasicFrameReceiver<kMaxCommandWire> keeps its RAM to those.
enum class RxResult : uint8_t { none, frame, error };

template <size_t kCapacity>
class BasicFrameReceiver {
 public:
  using Result = RxResult;

  // Feeds one byte. On Result::frame, frame() is valid until the next push; on Result::error,
  // error() says why the frame was dropped.
  Result push(uint8_t byte) {
    if (byte != 0) {
      if (overflow_) return Result::none;
      if (len_ >= kCapacity - 1) {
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
  const FrameView& frame() const { return frame_; }
  DecodeError error() const { return error_; }

 private:
  static_assert(kCapacity >= 2 && kCapacity <= kMaxWire, "a frame receiver holds 2 .. kMaxWire bytes");
  uint8_t buf_[kCapacity];
  size_t len_ = 0;
  bool overflow_ = false;
  FrameView frame_{};
  DecodeError error_ = DecodeError::ok;
};

using FrameReceiver = BasicFrameReceiver<kMaxWire>;

}  // namespace proto
}  // namespace jamrig
