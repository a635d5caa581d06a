// Corrupts random bytes of the golden frames and checks the CRC lets through no more than its 2^-16 share.
//
// Usage: corrupt_check VECTORS_DIR [TRIALS] [SEED]
// Two modes per trial: "wire" corrupts 1-4 bytes of the COBS-encoded frame (a noisy line), "body"
// corrupts 1-8 bytes of the decoded frame and re-encodes it (every trial reaches the CRC check).
// A corrupted frame that passes the CRC check is "undetected" (it may still fail later on version,
// id or length); the test fails when undetected / reached_crc exceeds 2^-16 beyond sampling noise,
// or when an accepted frame does not re-encode to itself.
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include <map>
#include <random>
#include <string>

#include "vectors.h"

using namespace jamrig::proto;

namespace {

struct Tally {
  unsigned long long trials = 0, reached_crc = 0, passed_crc = 0, accepted = 0;
  std::map<std::string, unsigned long long> by_error;

  void add(const jt::Decoded& d, const std::vector<uint8_t>& wire, const jt::Decoded& orig) {
    ++trials;
    const std::string e = decode_error_name(d.error);
    ++by_error[e];
    bool after_crc = e == "ok" || e == "wrong_version" || e == "unknown_message" || e == "bad_length";
    if (after_crc || e == "bad_crc") ++reached_crc;
    if (after_crc) ++passed_crc;
    if (d.error == DecodeError::ok) {
      ++accepted;
      if (d.reencoded != wire || d.same_result(orig)) {
        fprintf(stderr, "FATAL: accepted corruption %s does not re-encode to itself\n", jt::to_hex(wire).c_str());
        abort();
      }
    }
  }

  bool report(const char* mode) const {
    double expect = double(reached_crc) / 65536.0;
    double limit = expect + 6.0 * sqrt(expect) + 6.0;
    double rate = reached_crc ? double(passed_crc) / double(reached_crc) : 0.0;
    printf("%-5s trials=%llu reached_crc=%llu passed_crc=%llu (rate %.3g, bound 2^-16 = %.3g, expected <= %.1f, "
           "limit %.1f) accepted_as_valid=%llu\n",
           mode, trials, reached_crc, passed_crc, rate, 1.0 / 65536.0, expect, limit, accepted);
    printf("      errors:");
    for (const auto& kv : by_error) printf(" %s=%llu", kv.first.c_str(), kv.second);
    printf("\n");
    return double(passed_crc) <= limit;
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s VECTORS_DIR [TRIALS] [SEED]\n", argv[0]);
    return 2;
  }
  unsigned long long trials = argc > 2 ? strtoull(argv[2], nullptr, 10) : 1000000ULL;
  unsigned seed = argc > 3 ? unsigned(strtoul(argv[3], nullptr, 10)) : 12345u;
  std::vector<jt::Vector> valid;
  for (const jt::Vector& v : jt::load_vectors(argv[1]))
    if (v.valid) valid.push_back(v);
  std::vector<jt::Decoded> orig;
  std::vector<std::vector<uint8_t>> bodies;
  for (const jt::Vector& v : valid) {
    orig.push_back(jt::decode(v.wire));
    if (orig.back().error != DecodeError::ok) {
      fprintf(stderr, "vector %s does not decode\n", v.name.c_str());
      return 1;
    }
    std::vector<uint8_t> body(v.wire.size());
    size_t n = 0;
    cobs_decode(v.wire.data(), v.wire.size() - 1, body.data(), &n);
    body.resize(n);
    bodies.push_back(body);
  }
  std::mt19937_64 rng(seed);
  Tally wire_t, body_t;
  for (unsigned long long t = 0; t < trials; ++t) {
    size_t k = size_t(rng() % valid.size());
    if (t % 2 == 0) {
      std::vector<uint8_t> w = valid[k].wire;
      unsigned hits = 1 + unsigned(rng() % 4);
      for (unsigned h = 0; h < hits; ++h) w[rng() % (w.size() - 1)] ^= uint8_t(1 + rng() % 255);
      if (w == valid[k].wire) continue;  // two hits cancelled out
      wire_t.add(jt::decode(w), w, orig[k]);
    } else {
      std::vector<uint8_t> b = bodies[k];
      unsigned hits = 1 + unsigned(rng() % 8);
      for (unsigned h = 0; h < hits; ++h) b[rng() % b.size()] ^= uint8_t(1 + rng() % 255);
      if (b == bodies[k]) continue;
      std::vector<uint8_t> w(b.size() + b.size() / 254 + 2);
      w.resize(cobs_encode(b.data(), b.size(), w.data()));
      w.push_back(0);
      body_t.add(jt::decode(w), w, orig[k]);
    }
  }
  bool ok = wire_t.report("wire");
  ok = body_t.report("body") && ok;
  printf("corrupt_check: %s\n", ok ? "PASS (CRC misses within the 2^-16 bound)" : "FAIL (too many CRC misses)");
  return ok ? 0 : 1;
}
