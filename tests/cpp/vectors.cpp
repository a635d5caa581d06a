// Golden-vector loading, JSON field flattening and a generic visitor-based decoder for the native tests.
#include "vectors.h"

#include <fstream>
#include <stdexcept>

namespace jt {

using namespace jamrig::proto;
using nlohmann::json;

std::string Value::str() const { return is_text ? "\"" + s + "\"" : std::to_string(i); }

std::vector<uint8_t> from_hex(const std::string& hex) {
  if (hex.size() % 2) throw std::runtime_error("odd-length hex string");
  std::vector<uint8_t> out;
  for (size_t k = 0; k < hex.size(); k += 2) out.push_back(uint8_t(std::stoul(hex.substr(k, 2), nullptr, 16)));
  return out;
}

std::string to_hex(const std::vector<uint8_t>& b) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (uint8_t x : b) {
    s += d[x >> 4];
    s += d[x & 15];
  }
  return s;
}

// JSON strings are UTF-8; the wire text is Latin-1 (one byte per code point <= 0xFF).
static std::string utf8_to_latin1(const std::string& u) {
  std::string out;
  for (size_t k = 0; k < u.size(); ++k) {
    unsigned char c = static_cast<unsigned char>(u[k]);
    if (c < 0x80) {
      out += char(c);
    } else if ((c & 0xE0) == 0xC0 && k + 1 < u.size()) {
      unsigned cp = ((c & 0x1Fu) << 6) | (static_cast<unsigned char>(u[++k]) & 0x3Fu);
      if (cp > 0xFF) throw std::runtime_error("text code point above 0xFF");
      out += char(cp);
    } else {
      throw std::runtime_error("text code point above 0xFF");
    }
  }
  return out;
}

static void flatten_into(const json& j, const std::string& prefix, FieldMap& out) {
  if (!j.is_object()) throw std::runtime_error("fields must be a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string key = prefix + it.key();
    const json& v = it.value();
    if (v.is_object()) {
      flatten_into(v, key + ".", out);
    } else if (v.is_array()) {
      for (size_t i = 0; i < v.size(); ++i) flatten_into(v[i], key + "[" + std::to_string(i) + "].", out);
    } else if (v.is_string()) {
      out[key] = Value::text(utf8_to_latin1(v.get<std::string>()));
    } else if (v.is_number_integer()) {
      out[key] = Value::integer(v.get<int64_t>());
    } else {
      throw std::runtime_error("field " + key + " is neither integer, text, object nor array");
    }
  }
}

FieldMap flatten_json(const json& fields) {
  FieldMap out;
  flatten_into(fields, "", out);
  return out;
}

std::string describe(const FieldMap& f) {
  std::string s;
  for (const auto& kv : f) s += kv.first + "=" + kv.second.str() + " ";
  return s;
}

static json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  return json::parse(in);
}

std::vector<Vector> load_vectors(const std::string& dir) {
  std::vector<Vector> out;
  for (const char* file : {"valid.json", "invalid.json"}) {
    json arr = read_json(dir + "/" + file);
    if (!arr.is_array() || arr.empty()) throw std::runtime_error(std::string(file) + ": expected a non-empty list");
    for (const json& j : arr) {
      Vector v;
      v.name = j.at("name").get<std::string>();
      v.wire = from_hex(j.at("frame_hex").get<std::string>());
      v.valid = j.at("valid").get<bool>();
      if (v.valid) {
        v.message = j.at("message").get<std::string>();
        v.seq = j.at("seq").get<int>();
        v.fields = flatten_json(j.at("fields"));
      } else {
        v.error = j.at("error").get<std::string>();
      }
      out.push_back(v);
    }
  }
  return out;
}

namespace {

// for_each_field callback: collects every field under its flattened name.
struct Collector {
  FieldMap* out;
  std::string item;  // "samples[3]." while visiting an array item
  void operator()(const char* prefix, const char* name, int64_t v) {
    (*out)[item + prefix + name] = Value::integer(v);
  }
  void begin_item(const char* name, uint8_t i) { item = std::string(name) + "[" + std::to_string(i) + "]."; }
  void text(const char* name, const char* p, uint8_t n) { (*out)[item + name] = Value::text(std::string(p, n)); }
};

// visit_payload callback: flattens the message and re-encodes it with the frame's seq.
struct Visitor {
  Decoded* d;
  uint8_t seq;
  template <class M>
  void operator()(const M& m) {
    Collector c{&d->fields, ""};
    for_each_field(m, c);
    uint8_t wire[kMaxWire];
    size_t n = encode_message(m, seq, wire);
    d->reencoded.assign(wire, wire + n);
  }
};

}  // namespace

Decoded decode_view(const FrameView& view) {
  Decoded d;
  Visitor vis{&d, view.seq};
  d.error = visit_payload(view.msg_id, view.payload, view.payload_len, vis);
  if (d.error == DecodeError::ok) {
    d.message = message_name(view.msg_id);
    d.seq = view.seq;
  } else {
    d.fields.clear();
    d.reencoded.clear();
  }
  return d;
}

Decoded decode(const uint8_t* wire, size_t n) {
  std::vector<uint8_t> buf(n ? n : 1);
  FrameView view{};
  DecodeError e = decode_wire(wire, n, buf.data(), view);
  if (e != DecodeError::ok) {
    Decoded d;
    d.error = e;
    return d;
  }
  return decode_view(view);
}

}  // namespace jt
