// Link layer: receive, duplicate detection, reply cache and the ordered transmit path.
#include "link.h"

namespace jamrig {
namespace core {

// The schema's ids are three contiguous runs; a native test compares this with message_name()
// for all 256 ids (message_name's string table would cost 300 bytes of the Uno's RAM).
bool Link::known_id(uint8_t id) {
  return (id >= proto::msg_id::HELLO && id <= proto::msg_id::BYE) ||
         (id >= proto::msg_id::ACK && id <= proto::msg_id::STATUS) ||
         (id >= proto::msg_id::SAMPLES && id <= proto::msg_id::LOG);
}

Link::Rx Link::poll(Hal& hal, Command& cmd) {
  if (pending_ != nullptr) {
    flush(hal);
    if (pending_ != nullptr) return Rx::none;
  }
  for (;;) {
    int16_t b = hal.rx_byte();
    if (b < 0) return Rx::none;
    proto::FrameReceiver::Result r = rx_.push(uint8_t(b));
    if (r == proto::FrameReceiver::Result::none) continue;
    if (r == proto::FrameReceiver::Result::error) {
      // Back-to-back delimiters (an empty frame) are how a host resynchronises: not a bad frame.
      if (rx_.error() != proto::DecodeError::empty && frames_bad_ != 0xFFFF) ++frames_bad_;
      continue;
    }
    const proto::FrameView& f = rx_.frame();
    if (!known_id(f.msg_id)) {  // id not in the schema: fails to decode
      if (frames_bad_ != 0xFFFF) ++frames_bad_;
      continue;
    }
    uint16_t crc = f.crc;
    if (cache_valid_ && f.seq == key_seq_ && f.msg_id == key_id_ && crc == key_crc_) {
      pending_ = cache_;
      pending_len_ = cache_len_;
      flush(hal);
      return Rx::duplicate;
    }
    cmd_seq_ = f.seq;
    cmd_id_ = f.msg_id;
    cmd_crc_ = crc;
    cmd.frame = f;
    cmd.crc = crc;
    return Rx::command;
  }
}

void Link::flush(Hal& hal) {
  if (pending_ != nullptr) {
    if (hal.tx_free() < pending_len_) return;
    hal.tx_write(pending_, pending_len_);
    pending_ = nullptr;
  }
  while (fifo_len_ > 0) {
    uint8_t n = fifo_[0];
    if (hal.tx_free() < n) return;
    hal.tx_write(fifo_ + 1, n);
    uint8_t used = uint8_t(n + 1);
    for (uint8_t i = used; i < fifo_len_; ++i) fifo_[i - used] = fifo_[i];
    fifo_len_ = uint8_t(fifo_len_ - used);
  }
}

bool Link::stream_room(Hal& hal, uint16_t wire_bytes) const {
  return pending_ == nullptr && fifo_len_ == 0 && hal.tx_free() >= wire_bytes;
}

void Link::send_cached(Hal& hal, uint8_t n) {
  cache_len_ = n;
  cache_valid_ = true;
  key_seq_ = cmd_seq_;
  key_id_ = cmd_id_;
  key_crc_ = cmd_crc_;
  pending_ = cache_;
  pending_len_ = n;
  flush(hal);
}

void Link::queue_event(const uint8_t* wire, uint8_t n) {
  if (uint16_t(fifo_len_) + 1u + n > JAMRIG_EVENT_FIFO) {
    ++events_dropped_;
    return;
  }
  fifo_[fifo_len_] = n;
  for (uint8_t i = 0; i < n; ++i) fifo_[fifo_len_ + 1 + i] = wire[i];
  fifo_len_ = uint8_t(fifo_len_ + 1 + n);
}

}  // namespace core
}  // namespace jamrig
