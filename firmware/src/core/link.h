// Link layer: frames in, duplicate detection with the cached reply, ordered replies and events out.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "../protocol/frame.h"
#include "compiler.h"
#include "hal.h"

namespace jamrig {
namespace core {

#ifndef JAMRIG_EVENT_FIFO
#define JAMRIG_EVENT_FIFO 80
#endif

// A decoded command frame and its duplicate-detection key.
struct Command {
  proto::FrameView frame;
  uint16_t crc;
};

class Link {
 public:
  enum class Rx : uint8_t { none, command, duplicate };

  // Reads bytes until a whole frame arrives. command: a new command for the caller to answer
  // with reply(). duplicate: a retransmission, already answered from the cache. Frames that
  // fail to decode are counted in frames_bad() and get no reply. Reads nothing while a reply
  // still waits for room in the transmit queue.
  Rx poll(Hal& hal, Command& cmd);

  // The largest reply (CONFIG) framed: header, payload, CRC, COBS overhead and delimiter.
  static constexpr uint8_t kReplyMax =
      uint8_t(proto::kHeaderBytes + proto::Config::kFixedSize + proto::kCrcBytes + 2);

  // Answers the command last returned by poll() after executing it: encodes the reply into the
  // cache (with the command's key, so a retransmission gets it again) and sends it.
  template <class M>
  JAMRIG_NOINLINE void reply(Hal& hal, const M& msg) {
    static_assert(proto::kHeaderBytes + M::kFixedSize + proto::kCrcBytes + 2 <= kReplyMax,
                  "reply larger than the reply cache");
    cache_len_ = encode<M>(msg, cmd_seq_, cache_);
    cache_valid_ = true;
    key_seq_ = cmd_seq_;
    key_id_ = cmd_id_;
    key_crc_ = cmd_crc_;
    pending_ = cache_;
    pending_len_ = cache_len_;
    flush(hal);
  }

  // Refuses the command last returned by poll(): a NAK is not cached (the command was not
  // executed, so a retransmission is evaluated again) and the previous cache stays.
  JAMRIG_NOINLINE void refuse(Hal& hal, const proto::Nak& msg) {
    pending_len_ = encode<proto::Nak>(msg, cmd_seq_, nak_);
    pending_ = nak_;
    flush(hal);
  }

  // Queues an event under the next event sequence number; a full queue drops it (the host sees
  // the gap in the sequence numbers). kPayload bounds the payload (a LOG's text is variable).
  template <class M, size_t kPayload = M::kFixedSize>
  JAMRIG_NOINLINE void event(const M& msg) {
    uint8_t wire[proto::kHeaderBytes + kPayload + proto::kCrcBytes + 2];
    uint8_t n = encode<M, kPayload>(msg, event_seq_++, wire);
    queue_event(wire, n);
  }

  // Encodes and sends a stream frame (SAMPLES, at most 6 samples) with its own running number.
  JAMRIG_NOINLINE void stream(Hal& hal, const proto::Samples& msg) {
    constexpr size_t kPayload = proto::Samples::kFixedSize + 6 * proto::Sample::kSize;
    uint8_t wire[proto::kHeaderBytes + kPayload + proto::kCrcBytes + 2];
    uint8_t n = encode<proto::Samples, kPayload>(msg, stream_seq_++, wire);
    hal.tx_write(wire, n);
  }

  // Frames one message into wire (room for header + kPayload + CRC + 2).
  template <class M, size_t kPayload = M::kFixedSize>
  static uint8_t encode(const M& msg, uint8_t seq, uint8_t* wire) {
    return uint8_t(proto::encode_message<M, kPayload>(msg, seq, wire));
  }

  // Sends what waits: the pending reply first, then queued events, whole frames only.
  void flush(Hal& hal);
  // True when nothing waits and `wire_bytes` fit in the transmit queue (for telemetry).
  bool stream_room(Hal& hal, uint16_t wire_bytes) const;

  uint16_t frames_bad() const { return frames_bad_; }
  uint32_t events_dropped() const { return events_dropped_; }

  // True for every message id in the schema (device-to-host ones too).
  static bool known_id(uint8_t id);
  uint8_t event_seq() const { return event_seq_; }

 private:
  void queue_event(const uint8_t* wire, uint8_t n);

  proto::FrameReceiver rx_;
  static constexpr uint8_t kNakMax = uint8_t(proto::kHeaderBytes + proto::Nak::kFixedSize + proto::kCrcBytes + 2);
  uint8_t cache_[kReplyMax];
  uint8_t nak_[kNakMax];
  const uint8_t* pending_;  // a reply waiting for room in the transmit queue
  uint8_t pending_len_;
  uint8_t cmd_seq_;
  uint8_t cmd_id_;
  uint16_t cmd_crc_;
  uint8_t fifo_[JAMRIG_EVENT_FIFO];
  uint8_t fifo_len_;
  uint8_t cache_len_;
  bool cache_valid_;
  uint8_t key_seq_;
  uint8_t key_id_;
  uint16_t key_crc_;
  uint8_t event_seq_;
  uint8_t stream_seq_;
  uint16_t frames_bad_;
  uint32_t events_dropped_;
};

}  // namespace core
}  // namespace jamrig
