"""`make bench`: every benchmark, written to build/bench.json and build/bench.md."""
