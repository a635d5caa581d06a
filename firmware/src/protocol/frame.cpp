// Frame codec of the jamrig wire protocol: CRC, COBS, frame encode/decode, stream receiver.
#include "frame.h"

#if defined(__AVR__)
#include <util/crc16.h>
#endif

// The per-byte steps must inline into their loops whatever the inlining limit (the firmware
// builds with -finline-limit=3): a call per byte would double the cost of a frame.
#if defined(__GNUC__)
#define JAMRIG_INLINE inline __attribute__((always_inline))
#else
#define JAMRIG_INLINE inline
#endif

namespace jamrig {
namespace proto {

namespace {

// One byte into the CRC (the schema's: messages_gen.h). On the AVR avr-libc's _crc_xmodem_update,
// the same polynomial without a table: 23 cycles a byte and no flash for 256 entries; elsewhere
// the shift-and-xor form SPEC.md gives.
#if defined(__AVR__)
static_assert(kCrcPolynomial == 0x1021, "_crc_xmodem_update shifts the polynomial 0x1021");
JAMRIG_INLINE uint16_t crc_step(uint16_t crc, uint8_t b) { return _crc_xmodem_update(crc, b); }
#else
JAMRIG_INLINE uint16_t crc_step(uint16_t crc, uint8_t b) {
  crc = uint16_t(crc ^ (uint16_t(b) << 8));
  for (uint8_t i = 0; i < 8; ++i) crc = (crc & 0x8000) ? uint16_t((crc << 1) ^ kCrcPolynomial) : uint16_t(crc << 1);
  return crc;
}
#endif

}  // namespace

uint16_t crc16_ccitt_false(const uint8_t* data, size_t n, uint16_t crc) {
  const uint8_t* end = data + n;
  while (data != end) crc = crc_step(crc, *data++);
  return crc;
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

namespace {

// One COBS byte: copied, or (a zero, or a full run of 254) the run's code byte closed and the
// next run opened. Works on the caller's locals so that they stay in registers.
JAMRIG_INLINE void cobs_put(uint8_t*& code_at, uint8_t*& o, uint8_t& code, uint8_t b) {
  if (b != 0) {
    *o++ = b;
    if (++code != 0xFF) return;
  }
  *code_at = code;
  code_at = o++;
  code = 1;
}

// COBS with the CRC computed on the way: one pass over the frame's bytes (header, payload pieces,
// then the CRC itself), on the AVR 36 cycles a byte.
struct CobsCrcWriter {
  uint8_t* code_at;
  uint8_t* o;
  uint8_t code;
  uint16_t crc;

  explicit CobsCrcWriter(uint8_t* wire) : code_at(wire), o(wire + 1), code(1), crc(kCrcInit) {}

  void put_crc(const uint8_t* p, size_t n) {
    uint8_t* ca = code_at;
    uint8_t* op = o;
    uint8_t c = code;
    uint16_t r = crc;
    const uint8_t* end = p + n;
#if defined(__AVR__)
    // The loop below, by hand: 36 cycles a byte (avr-gcc's own keeps the output pointer out of Y
    // and its post-increment, and costs more). Same steps, same order: the CRC step (avr-libc's
    // _crc_xmodem_update, instruction for instruction), then the byte copied or its run closed.
    // make test proves it byte for byte against the C loop (tests/hil/test_frame_avr.py runs this
    // file in simavr on the golden vectors).
    uint8_t hi = uint8_t(r >> 8), lo = uint8_t(r), b;  // r30, r31: the step's temporaries
    __asm__ __volatile__(
        "1: cp %A[p], %A[end]\n\t"
        "cpc %B[p], %B[end]\n\t"
        "breq 9f\n\t"
        "ld %[b], X+\n\t"
        "eor %[hi], %[b]\n\t"
        "mov r0, %[hi]\n\t"
        "swap r0\n\t"
        "mov r30, r0\n\t"
        "andi r30, 0x0f\n\t"
        "eor r30, %[hi]\n\t"
        "mov r31, %[hi]\n\t"
        "eor r31, r0\n\t"
        "lsl r31\n\t"
        "andi r31, 0xe0\n\t"
        "eor r30, r31\n\t"
        "mov r31, r0\n\t"
        "eor r31, %[hi]\n\t"
        "andi r31, 0xf0\n\t"
        "lsr r31\n\t"
        "mov r0, %[hi]\n\t"
        "lsl r0\n\t"
        "rol r31\n\t"
        "lsr %[hi]\n\t"
        "lsr %[hi]\n\t"
        "lsr %[hi]\n\t"
        "andi %[hi], 0x1f\n\t"
        "eor %[hi], r31\n\t"
        "eor %[hi], %[lo]\n\t"
        "mov %[lo], r30\n\t"
        "tst %[b]\n\t"
        "breq 2f\n\t"
        "st Y+, %[b]\n\t"
        "inc %[c]\n\t"
        "cpi %[c], 0xFF\n\t"
        "brne 1b\n\t"
        "2: movw r30, %[ca]\n\t"
        "st Z, %[c]\n\t"
        "movw %[ca], r28\n\t"
        "adiw r28, 1\n\t"
        "ldi %[c], 1\n\t"
        "rjmp 1b\n\t"
        "9:\n\t"
        : [p] "+x"(p), [op] "+y"(op), [ca] "+r"(ca), [c] "+d"(c), [hi] "+d"(hi), [lo] "+r"(lo), [b] "=&r"(b)
        : [end] "r"(end)
        : "r0", "r30", "r31", "memory");
    r = uint16_t((uint16_t(hi) << 8) | lo);
#else
    while (p != end) {
      uint8_t b = *p++;
      r = crc_step(r, b);
      cobs_put(ca, op, c, b);
    }
#endif
    code_at = ca;
    o = op;
    code = c;
    crc = r;
  }
  // Closes the last run; returns the encoded length (no delimiter).
  size_t close(const uint8_t* wire) {
    *code_at = code;
    return size_t(o - wire);
  }
  // The CRC (little-endian), the last run and the delimiter; returns the wire length.
  size_t finish(uint8_t* wire) {
    uint16_t r = crc;
    cobs_put(code_at, o, code, uint8_t(r));
    cobs_put(code_at, o, code, uint8_t(r >> 8));
    size_t n = close(wire);
    wire[n] = 0;
    return n + 1;
  }
};

}  // namespace

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  uint8_t* code_at = out;
  uint8_t* o = out + 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) cobs_put(code_at, o, code, in[i]);
  *code_at = code;
  return size_t(o - out);
}

size_t encode_gather(uint8_t msg_id, uint8_t seq, const Piece* pieces, uint8_t n_pieces, uint8_t* wire) {
  const uint8_t header[kHeaderBytes] = {kProtocolVersion, msg_id, seq};
  CobsCrcWriter w(wire);
  w.put_crc(header, kHeaderBytes);
  for (uint8_t i = 0; i < n_pieces; ++i) w.put_crc(pieces[i].data, pieces[i].n);
  return w.finish(wire);
}

size_t finish_frame(const uint8_t* payload, size_t n, uint8_t msg_id, uint8_t seq, uint8_t* wire) {
  Piece p{payload, n};
  return encode_gather(msg_id, seq, &p, 1, wire);
}

size_t encode_frame(uint8_t msg_id, uint8_t seq, const uint8_t* payload, size_t n, uint8_t* wire) {
  if (n > kMaxPayload) return 0;
  return finish_frame(payload, n, msg_id, seq, wire);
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

}  // namespace proto
}  // namespace jamrig
