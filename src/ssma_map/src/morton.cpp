#include "ssma_map/morton.h"

#include <array>

namespace ssma_map {

void radixSort(std::vector<uint64_t>& v, std::vector<uint64_t>& scratch, unsigned bits) {
  constexpr unsigned kDigit = 11;
  constexpr size_t kBuckets = size_t{1} << kDigit;
  if (v.size() < 2) return;
  scratch.resize(v.size());
  std::array<uint32_t, kBuckets> count;
  for (unsigned shift = 0; shift < bits; shift += kDigit) {
    count.fill(0);
    for (uint64_t x : v) ++count[(x >> shift) & (kBuckets - 1)];
    if (count[(v[0] >> shift) & (kBuckets - 1)] == v.size()) continue;  // digit shared by all
    uint32_t sum = 0;
    for (uint32_t& c : count) {
      const uint32_t n = c;
      c = sum;
      sum += n;
    }
    for (uint64_t x : v) scratch[count[(x >> shift) & (kBuckets - 1)]++] = x;
    v.swap(scratch);
  }
}

}  // namespace ssma_map
