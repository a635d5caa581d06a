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
    send_cached(hal, encode<M>(msg, cmd_seq_, cache_));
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

  // Encodes and sends a SAMPLES frame of n (at most 6) samples with its own running number. The
  // samples are framed where they lie (their memory is their wire form on the AVR and on
  // little-endian hosts), so the frame costs one pass over its bytes.
  JAMRIG_NOINLINE void stream(Hal& hal, uint32_t first_counter, uint32_t dropped_total,
                              const proto::Sample* const* samples, uint8_t n) {
    constexpr uint8_t kMax = 6;
    proto::Samples fixed;  // the counters through the generated packer, without samples
    fixed.first_counter = first_counter;
    fixed.dropped_total = dropped_total;
    fixed.samples_count = 0;
    uint8_t counters[proto::Samples::kFixedSize];
    proto::Piece pieces[1 + kMax];
    pieces[0] = proto::Piece{counters, proto::pack_payload(fixed, counters)};
    uint8_t packed[proto::memory_is_wire(static_cast<const proto::Sample*>(nullptr)) ? 1 : kMax * proto::Sample::kSize];
    if (n > kMax) n = kMax;
    for (uint8_t i = 0; i < n; ++i) {
      const uint8_t* bytes;
      if (proto::memory_is_wire(samples[i])) {
        bytes = reinterpret_cast<const uint8_t*>(samples[i]);
      } else {
        proto::pack(*samples[i], packed + i * proto::Sample::kSize);
        bytes = packed + i * proto::Sample::kSize;
      }
      pieces[1 + i] = proto::Piece{bytes, proto::Sample::kSize};
    }
    uint8_t wire[proto::kHeaderBytes + proto::Samples::kFixedSize + kMax * proto::Sample::kSize +
                 proto::kCrcBytes + 2];
    size_t w = proto::encode_gather(proto::Samples::kId, stream_seq_++, pieces, uint8_t(1 + n), wire);
    hal.tx_write(wire, uint16_t(w));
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
  // The reply of n bytes just encoded into the cache: keyed to its command, then sent (the part
  // every reply<M>() shares, out of line so that each message type costs only its encoder).
  JAMRIG_NOINLINE void send_cached(Hal& hal, uint8_t n);

  proto::BasicFrameReceiver<proto::kMaxCommandWire> rx_;  // commands only: the host sends nothing longer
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
