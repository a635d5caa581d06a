// Instantiates every generated template (visit_payload, for_each_field, encode_message) in C++11 mode.
#include "frame.h"

namespace jamrig {
namespace proto {
namespace {

struct CountFields {
  unsigned long n = 0;
  void operator()(const char*, const char*, int64_t) { ++n; }
  void begin_item(const char*, uint8_t) { ++n; }
  void text(const char*, const char*, uint8_t len) { n += len; }
};

struct Reencode {
  uint8_t seq;
  unsigned long fields;
  size_t wire_len;
  template <class M>
  void operator()(const M& m) {
    CountFields c;
    for_each_field(m, c);
    fields = c.n;
    uint8_t wire[kMaxWire];
    wire_len = encode_message(m, seq, wire);
  }
};

}  // namespace

// Used by the tests to check the C++11 build of the templates; returns the re-encoded length.
size_t cxx11_reencode(const FrameView& view, unsigned long* fields) {
  Reencode r{view.seq, 0, 0};
  if (visit_payload(view.msg_id, view.payload, view.payload_len, r) != DecodeError::ok) return 0;
  if (fields) *fields = r.fields;
  return r.wire_len;
}

}  // namespace proto
}  // namespace jamrig
