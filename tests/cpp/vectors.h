// Golden-vector loading and a generic decode (decode_wire + visit_payload) shared by the native tests.
#pragma once
#include <stdint.h>

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "frame.h"

namespace jt {

// One decoded field value: an integer, or the bytes of a trailing text field.
struct Value {
  bool is_text = false;
  int64_t i = 0;
  std::string s;
  static Value integer(int64_t v) { Value x; x.i = v; return x; }
  static Value text(const std::string& v) { Value x; x.is_text = true; x.s = v; return x; }
  bool operator==(const Value& o) const { return is_text == o.is_text && (is_text ? s == o.s : i == o.i); }
  bool operator!=(const Value& o) const { return !(*this == o); }
  std::string str() const;
};

// Flattened fields: "config.steps_per_mm", "samples[2].t_us", "text" (as for_each_field visits them).
using FieldMap = std::map<std::string, Value>;

struct Decoded {
  jamrig::proto::DecodeError error = jamrig::proto::DecodeError::ok;
  std::string message;  // schema name, empty unless error == ok
  uint8_t seq = 0;
  FieldMap fields;
  std::vector<uint8_t> reencoded;  // encode_message() of the decoded message with the decoded seq
  bool same_result(const Decoded& o) const {
    return error == o.error && message == o.message && seq == o.seq && fields == o.fields;
  }
};

struct Vector {
  std::string name;
  std::vector<uint8_t> wire;
  bool valid = false;
  std::string message;  // valid only
  int seq = -1;         // valid only
  FieldMap fields;      // valid only
  std::string error;    // invalid only
};

std::vector<uint8_t> from_hex(const std::string& hex);
std::string to_hex(const std::vector<uint8_t>& b);
FieldMap flatten_json(const nlohmann::json& fields);
std::string describe(const FieldMap& f);

// Reads valid.json then invalid.json from dir; throws std::runtime_error on a malformed file.
std::vector<Vector> load_vectors(const std::string& dir);

// Hands an already-checked frame view to visit_payload and fills the result.
Decoded decode_view(const jamrig::proto::FrameView& view);
// decode_wire + visit_payload of one whole wire frame.
Decoded decode(const uint8_t* wire, size_t n);
inline Decoded decode(const std::vector<uint8_t>& w) { return decode(w.data(), w.size()); }

}  // namespace jt
