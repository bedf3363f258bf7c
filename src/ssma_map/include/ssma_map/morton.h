// Morton (Z-order) codes of OctoMap keys and a radix sort over them. Sorting a batch of
// voxel updates by Morton code puts them in the octree's depth-first child order, so one
// walk down the tree serves every update that shares a branch (see MobilityOcTree::apply*).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

// OcTreeKey.h needs size_t and std::vector declared before it.
#include <octomap/OcTreeKey.h>

namespace ssma_map {

/// Spreads the 16 bits of `v` to every third bit (bit i -> bit 3i).
inline uint64_t spreadBits3(uint64_t v) {
  v &= 0xffffull;
  v = (v | (v << 16)) & 0x0000ff0000ffull;
  v = (v | (v << 8)) & 0x00f00f00f00full;
  v = (v | (v << 4)) & 0x0c30c30c30c3ull;
  v = (v | (v << 2)) & 0x249249249249ull;
  return v;
}

/// Inverse of spreadBits3.
inline uint16_t compactBits3(uint64_t v) {
  v &= 0x249249249249ull;
  v = (v | (v >> 2)) & 0x0c30c30c30c3ull;
  v = (v | (v >> 4)) & 0x00f00f00f00full;
  v = (v | (v >> 8)) & 0x0000ff0000ffull;
  v = (v | (v >> 16)) & 0xffffull;
  return static_cast<uint16_t>(v);
}

/// 48-bit Morton code with x in bit 0 of each triple, y in bit 1, z in bit 2: the triple
/// at bits [3(15-d), 3(15-d)+2] is OctoMap's child index at depth d (computeChildIdx).
inline uint64_t mortonCode(const octomap::OcTreeKey& k) {
  return spreadBits3(k[0]) | (spreadBits3(k[1]) << 1) | (spreadBits3(k[2]) << 2);
}

/// The key of a Morton code.
inline octomap::OcTreeKey mortonKey(uint64_t code) {
  return octomap::OcTreeKey(compactBits3(code), compactBits3(code >> 1), compactBits3(code >> 2));
}

/// Child index (0..7) at tree depth `depth` (0 = the root's children) of a code shifted
/// left by `tag_bits` (the low bits carry a tag, e.g. hit/miss).
inline unsigned mortonChild(uint64_t tagged, unsigned depth, unsigned tag_bits) {
  return static_cast<unsigned>((tagged >> (tag_bits + 3 * (15 - depth))) & 7u);
}

/// Sorts `v` ascending by its low `bits` bits (LSD radix, 11-bit digits). Passes over digits
/// that every element shares are skipped: a local scan shares its high bits.
/// `scratch` is reused between calls to avoid allocations.
void radixSort(std::vector<uint64_t>& v, std::vector<uint64_t>& scratch, unsigned bits = 49);

}  // namespace ssma_map
