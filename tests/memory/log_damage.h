#pragma once
// Damage for copies of a memory log, as the store may meet it on disk: a few bits flipped at
// random offsets (even trials) or the file cut at a random offset (odd trials). Returns the
// records the damage touched, by index, given each record's end offset in the clean log.
#include <algorithm>
#include <cstdint>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace uniwm::test {

inline std::set<std::size_t> damage_log_bytes(std::string& bytes, const std::vector<std::uint64_t>& ends, std::mt19937& rng, int trial,
                                              int max_flips) {
  auto record_of = [&](std::uint64_t offset) { return static_cast<std::size_t>(std::upper_bound(ends.begin(), ends.end(), offset) - ends.begin()); };
  std::set<std::size_t> touched;
  if (trial % 2 == 0) {
    for (int f = 0, flips = 1 + static_cast<int>(rng() % static_cast<unsigned>(max_flips)); f < flips; ++f) {
      const std::uint64_t at = rng() % bytes.size();
      bytes[at] ^= static_cast<char>(1u << (rng() % 8));
      touched.insert(record_of(at));
    }
  } else {
    const std::uint64_t cut = rng() % bytes.size();
    bytes.resize(cut);
    for (std::size_t r = record_of(cut); r < ends.size(); ++r) touched.insert(r);
  }
  return touched;
}

}  // namespace uniwm::test
