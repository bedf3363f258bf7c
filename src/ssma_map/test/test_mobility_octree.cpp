// MobilityOcTree: node payload, pruning, .ot round trip, .bt for OctoMap, corrupt files.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>

#include "ssma_map/mobility_octree.h"
#include "ssma_map/morton.h"

using namespace ssma_map;

namespace {

std::vector<EvidenceUpdate> sortedUpdates(std::vector<EvidenceUpdate> u) {
  std::sort(u.begin(), u.end(), [](const EvidenceUpdate& a, const EvidenceUpdate& b) { return a.code < b.code; });
  return u;
}

// A 16 x 16 x 2 voxel slab of occupied ground at z in [0, 0.2) with class `label` (strong
// proprioceptive evidence), aligned to an octree block so that it can prune.
void addSlab(MobilityOcTree& tree, int label, int x0 = 0) {
  std::vector<uint64_t> occ;
  std::vector<EvidenceUpdate> ev;
  std::array<float, 3> lr{-3, -3, -3};
  lr[label] = 3;
  for (int ix = 0; ix < 16; ++ix)
    for (int iy = 0; iy < 16; ++iy)
      for (int iz = 0; iz < 2; ++iz) {
        const octomap::OcTreeKey k = tree.coordToKey((x0 + ix + 0.5) * 0.1, (iy + 0.5) * 0.1, (iz + 0.5) * 0.1);
        occ.push_back(mortonCode(k) << 1 | 1u);
        ev.push_back({mortonCode(k), lr, kSourceProprio});
      }
  std::vector<uint64_t> scratch;
  for (int i = 0; i < 6; ++i) {  // enough hits to reach the clamping bound
    radixSort(occ, scratch);
    tree.applyOccupancy(occ);
  }
  EvidenceRule rule;
  rule.proprio_occupancy_log_odds = 0.0f;
  tree.applyEvidence(sortedUpdates(ev), rule);
}

// Every leaf of `a` exists in `b` with the same occupancy and evidence.
void expectSameLeaves(const MobilityOcTree& a, const MobilityOcTree& b) {
  size_t n = 0;
  for (auto it = a.begin_leafs(); it != a.end_leafs(); ++it, ++n) {
    const MobilityOcTreeNode* m = b.search(it.getKey(), it.getDepth());
    ASSERT_NE(m, nullptr);
    EXPECT_FLOAT_EQ(m->getLogOdds(), it->getLogOdds());
    EXPECT_EQ(m->deficits(), it->deficits());
    EXPECT_EQ(m->sources(), it->sources());
  }
  EXPECT_GT(n, 0u);
}

std::string writeOt(const MobilityOcTree& t) {
  std::ostringstream s;
  EXPECT_TRUE(t.writeMobilityTree(s));
  return s.str();
}

}  // namespace

TEST(MobilityOcTreeNode, PayloadFitsIntoOcTreeNodeSize) {
  EXPECT_EQ(sizeof(MobilityOcTreeNode), sizeof(octomap::OcTreeNode));
  EXPECT_EQ(sizeof(MobilityOcTreeNode), 16u);
}

TEST(MobilityOcTreeNode, EvidenceIsNormalisedAndQuantised) {
  MobilityOcTreeNode n;
  EXPECT_FALSE(n.hasEvidence());
  n.setEvidence({1.0f, 2.0f, -1.5f}, kSourceVisual);
  const auto e = n.evidence();
  EXPECT_NEAR(e[0], -1.0f, kEvidenceStep / 2);
  EXPECT_FLOAT_EQ(e[1], 0.0f);
  EXPECT_NEAR(e[2], -3.5f, kEvidenceStep / 2);
  n.setEvidence({0.0f, -100.0f, 0.0f}, kSourceProprio);
  EXPECT_NEAR(n.evidence()[1], -kMaxEvidenceDeficit, 1e-6);  // saturates instead of wrapping
  EXPECT_EQ(n.sources(), kSourceProprio);
}

TEST(MobilityOcTree, BatchedOccupancyMatchesOctomapUpdateNode) {
  MobilityOcTree tree(0.1);
  octomap::OcTree ref(0.1);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> coord(32768 - 40, 32768 + 40);
  std::vector<uint64_t> scratch;
  for (int round = 0; round < 20; ++round) {
    octomap::KeySet seen;
    std::vector<uint64_t> batch;
    for (int i = 0; i < 2000; ++i) {
      const octomap::OcTreeKey k(coord(rng), coord(rng), coord(rng) / 8 + 28672);
      if (!seen.insert(k).second) continue;
      const bool hit = (rng() % 3) == 0;
      batch.push_back(mortonCode(k) << 1 | (hit ? 1u : 0u));
      ref.updateNode(k, hit, false);
    }
    radixSort(batch, scratch);
    tree.applyOccupancy(batch);
  }
  EXPECT_EQ(tree.size(), ref.size());
  size_t n = 0;
  for (auto it = ref.begin_leafs(); it != ref.end_leafs(); ++it, ++n) {
    const MobilityOcTreeNode* m = tree.search(it.getKey(), it.getDepth());
    ASSERT_NE(m, nullptr);
    ASSERT_FLOAT_EQ(m->getLogOdds(), it->getLogOdds());
  }
  EXPECT_GT(n, 10000u);
}

TEST(MobilityOcTree, PruningKeepsClassesAndSavesMemory) {
  MobilityOcTree tree(0.1);
  addSlab(tree, 0, 0);
  addSlab(tree, 2, 16);
  // The batched update prunes on the way back; re-expanding shows what pruning saved.
  const size_t pruned_nodes = tree.size();
  const size_t pruned_memory = tree.memoryUsage();
  tree.expand();
  EXPECT_GT(tree.size(), 3 * pruned_nodes);
  EXPECT_GT(tree.memoryUsage(), 3 * pruned_memory);
  auto label_at = [&](double x, double y, double z) {
    const MobilityOcTreeNode* n = tree.search(x, y, z);
    EXPECT_NE(n, nullptr);
    if (!n) return -1;
    const auto& d = n->deficits();
    return static_cast<int>(std::min_element(d.begin(), d.end()) - d.begin());
  };
  EXPECT_EQ(label_at(0.55, 0.55, 0.05), 0);
  EXPECT_EQ(label_at(2.15, 0.85, 0.15), 2);
  tree.prune();
  EXPECT_EQ(tree.size(), pruned_nodes);
  EXPECT_EQ(label_at(0.55, 0.55, 0.05), 0);
  EXPECT_EQ(label_at(1.45, 1.45, 0.15), 0);
  EXPECT_EQ(label_at(2.15, 0.85, 0.15), 2);
  EXPECT_EQ(label_at(3.15, 0.05, 0.05), 2);
  // Different classes never merge: the two slabs stay separate subtrees.
  const MobilityOcTreeNode* a = tree.search(0.55, 0.55, 0.05);
  const MobilityOcTreeNode* b = tree.search(2.15, 0.85, 0.15);
  EXPECT_NE(a, b);
}

TEST(MobilityOcTree, CollapsibleOnlyWithinTolerance) {
  MobilityOcTree tree(0.1);
  tree.setEvidenceTolerance(2);
  // Eight voxels of one block, equal occupancy, evidence differing by d quanta.
  for (int d : {2, 3}) {
    tree.clear();
    std::vector<EvidenceUpdate> ev;
    for (int i = 0; i < 8; ++i) {
      const octomap::OcTreeKey k(32768 + (i & 1), 32768 + ((i >> 1) & 1), 32768 + ((i >> 2) & 1));
      const float extra = i == 0 ? d * kEvidenceStep : 0.0f;
      ev.push_back({mortonCode(k), {0.0f, -1.0f - extra, -2.0f}, kSourceVisual});
    }
    EvidenceRule rule;
    rule.visual_clamp = 7.0f;
    tree.applyEvidence(sortedUpdates(ev), rule);
    const MobilityOcTreeNode* leaf = tree.search(octomap::OcTreeKey(32768, 32768, 32768));
    const bool merged = tree.search(octomap::OcTreeKey(32769, 32769, 32769)) == leaf;
    EXPECT_EQ(merged, d <= 2) << "deficit difference " << d;
  }
}

TEST(MobilityOcTree, OtRoundTripKeepsOccupancyAndClasses) {
  MobilityOcTree tree(0.1);
  addSlab(tree, 1, 0);
  std::mt19937 rng(5);
  std::vector<EvidenceUpdate> ev;
  for (int i = 0; i < 500; ++i) {
    const octomap::OcTreeKey k(32700 + rng() % 100, 32700 + rng() % 100, 32768 + rng() % 4);
    ev.push_back({mortonCode(k), {float(rng() % 7) - 3, float(rng() % 7) - 3, float(rng() % 7) - 3}, kSourceVisual});
  }
  std::sort(ev.begin(), ev.end(), [](const auto& a, const auto& b) { return a.code < b.code; });
  ev.erase(std::unique(ev.begin(), ev.end(), [](const auto& a, const auto& b) { return a.code == b.code; }), ev.end());
  tree.applyEvidence(ev, EvidenceRule());
  const std::string bytes = writeOt(tree);

  std::istringstream in(bytes);
  std::string error;
  std::unique_ptr<MobilityOcTree> back = MobilityOcTree::readMobilityTree(in, &error);
  ASSERT_TRUE(back) << error;
  EXPECT_EQ(back->size(), tree.size());
  EXPECT_DOUBLE_EQ(back->getResolution(), 0.1);
  expectSameLeaves(tree, *back);
  expectSameLeaves(*back, tree);

  // OctoMap's own factory reads the file too (the type is registered by name).
  std::istringstream in2(bytes);
  std::unique_ptr<octomap::AbstractOcTree> generic(octomap::AbstractOcTree::read(in2));
  auto* typed = dynamic_cast<MobilityOcTree*>(generic.get());
  ASSERT_NE(typed, nullptr);
  expectSameLeaves(tree, *typed);
}

TEST(MobilityOcTree, BtIsAnOctomapOcTree) {
  MobilityOcTree tree(0.1);
  addSlab(tree, 0, 0);
  std::vector<uint64_t> freev;
  for (int iz = 2; iz < 10; ++iz) freev.push_back(mortonCode(tree.coordToKey(0.55, 0.55, iz * 0.1 + 0.05)) << 1);
  std::vector<uint64_t> scratch;
  radixSort(freev, scratch);
  tree.applyOccupancy(freev);
  std::stringstream bt;
  ASSERT_TRUE(tree.writeOccupancyBinary(bt));
  octomap::OcTree ref(0.05);
  ASSERT_TRUE(ref.readBinary(bt));
  EXPECT_DOUBLE_EQ(ref.getResolution(), 0.1);
  EXPECT_EQ(ref.size(), tree.size());
  size_t n = 0;
  for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it, ++n) {
    const octomap::OcTreeNode* m = ref.search(it.getKey(), it.getDepth());
    ASSERT_NE(m, nullptr);
    EXPECT_EQ(ref.isNodeOccupied(m), tree.isNodeOccupied(*it));
  }
  EXPECT_GT(n, 8u);
}

TEST(MobilityOcTree, CorruptFilesAreRefusedWithAReason) {
  MobilityOcTree tree(0.1);
  addSlab(tree, 2, 0);
  addSlab(tree, 0, 40);
  const std::string good = writeOt(tree);
  const size_t data_at = good.find("\ndata\n") + 6;
  ASSERT_NE(data_at, std::string::npos + 6);

  auto refused = [](const std::string& bytes, const std::string& expect_in_reason) {
    std::istringstream in(bytes);
    std::string error;
    const bool ok = static_cast<bool>(MobilityOcTree::readMobilityTree(in, &error));
    EXPECT_FALSE(ok);
    EXPECT_NE(error.find(expect_in_reason), std::string::npos) << "reason: " << error;
  };
  refused(good.substr(0, good.size() - 7), "truncated");
  std::string flipped = good;
  flipped[data_at + (good.size() - data_at) / 2] ^= 0x10;
  refused(flipped, "checksum");
  refused("garbage\n", "not an OctoMap");
  std::string other = good;
  other.replace(other.find("id MobilityOcTree"), 17, "id ColorOcTree   ");
  refused(other, "ColorOcTree");

  // Without the checksum line the node count still catches a truncation, and
  // OctoMap's generic reader does not recurse on garbage (it yields an empty tree).
  std::string unchecked = good;
  const size_t tag = unchecked.find("# ssma_map");
  unchecked.erase(tag, unchecked.find('\n', tag) - tag + 1);
  refused(unchecked.substr(0, unchecked.size() - 7), "truncated");
  std::istringstream in(unchecked.substr(0, unchecked.size() - 7));
  std::unique_ptr<octomap::AbstractOcTree> generic(octomap::AbstractOcTree::read(in));
  ASSERT_TRUE(generic);
  EXPECT_EQ(generic->size(), 0u);
}

namespace {

// The reason readMobilityTree gives for `bytes`; "" when it reads them.
std::string reasonFor(const std::string& bytes) {
  std::istringstream in(bytes);
  std::string error;
  if (MobilityOcTree::readMobilityTree(in, &error)) return "";
  EXPECT_FALSE(error.empty());
  return error;
}

// `ot` with the header line starting with `key` replaced by `line`.
std::string withHeaderLine(std::string ot, const std::string& key, const std::string& line) {
  const size_t at = ot.find("\n" + key) + 1;
  EXPECT_NE(at, 0u) << key;
  return ot.replace(at, ot.find('\n', at) - at, line);
}

}  // namespace

TEST(MobilityOcTree, HeaderSizesAreCheckedBeforeTheyAreUsed) {
  MobilityOcTree tree(0.1);
  addSlab(tree, 1, 0);
  const std::string good = writeOt(tree);
  ASSERT_EQ(reasonFor(good), "");
  std::string unchecked = good;
  const size_t tag = unchecked.find("# ssma_map");
  unchecked.erase(tag, unchecked.find('\n', tag) - tag + 1);
  ASSERT_EQ(reasonFor(unchecked), "");

  // A node count far beyond the data is refused before a node is made (a trusting reader
  // would reserve or recurse for 10^15 nodes); so are counts that are not numbers.
  EXPECT_NE(
      reasonFor(withHeaderLine(unchecked, "size", "size 1000000000000000")).find("header says 1000000000000000 nodes"),
      std::string::npos);
  EXPECT_NE(reasonFor(withHeaderLine(unchecked, "size", "size 99999999999999999999999")).find("not a number"),
            std::string::npos);
  EXPECT_NE(reasonFor(withHeaderLine(unchecked, "size", "size -3")).find("not a number"), std::string::npos);
  EXPECT_NE(reasonFor(withHeaderLine(good, "size", "size 1")).find("header says 1 nodes"), std::string::npos);
  // The checksum line's byte count is compared with the data, never used to read.
  const std::string huge_bytes =
      withHeaderLine(good, "# ssma_map", good.substr(good.find("# ssma_map"), 35) + " bytes 18446744073709551");
  EXPECT_NE(reasonFor(huge_bytes).find("header says 18446744073709551"), std::string::npos) << reasonFor(huge_bytes);
  // Resolutions a map cannot have.
  for (const char* res : {"res 1e300", "res 0", "res -0.1", "res 1e-9"})
    EXPECT_NE(reasonFor(withHeaderLine(good, "res", res)).find("outside"), std::string::npos) << res;
  for (const char* res : {"res nan", "res inf", "res 0.1x", "res 1e999"})
    EXPECT_NE(reasonFor(withHeaderLine(good, "res", res)).find("not a number"), std::string::npos) << res;
  // A header that never reaches 'data' is given up after 4 KiB, however long the file.
  const std::string endless = "# Octomap OcTree file\n" + std::string(1 << 20, '#');
  EXPECT_NE(reasonFor(endless).find("no 'data' line in the first 4096 bytes"), std::string::npos);
  EXPECT_NE(reasonFor(std::string(1 << 20, 'x')).find("not an OctoMap .ot file"), std::string::npos);
  EXPECT_NE(reasonFor("").find("empty"), std::string::npos);
  EXPECT_NE(reasonFor(good.substr(0, good.find("\ndata\n"))).find("truncated"), std::string::npos);
  // The .bt export is refused as what it is.
  std::stringstream bt;
  ASSERT_TRUE(tree.writeOccupancyBinary(bt));
  EXPECT_NE(reasonFor(bt.str()).find("binary (.bt) file"), std::string::npos) << reasonFor(bt.str());
}

TEST(MobilityOcTree, EveryTruncationAndRandomDataIsRefused) {
  MobilityOcTree tree(0.1);
  addSlab(tree, 2, 0);
  addSlab(tree, 0, 16);
  const std::string good = writeOt(tree);
  std::string unchecked = good;
  const size_t tag = unchecked.find("# ssma_map");
  unchecked.erase(tag, unchecked.find('\n', tag) - tag + 1);
  // Every cut, with and without the checksum line (the node count then catches it).
  for (const std::string& file : {good, unchecked})
    for (size_t n = 0; n < file.size(); ++n) ASSERT_NE(reasonFor(file.substr(0, n)), "") << "cut at " << n;
  std::mt19937 rng(16);
  const size_t data_at = unchecked.find("\ndata\n") + 6;
  for (int trial = 0; trial < 200; ++trial) {
    std::string noise(1 + rng() % 5000, '\0');
    for (char& c : noise) c = static_cast<char>(rng());
    EXPECT_NE(reasonFor(noise), "");
    // A whole header over random node data of the right length: the structural checks (no
    // checksum to catch it) refuse it, or it is a valid tree of that many nodes.
    std::string body = unchecked;
    for (size_t i = data_at; i < body.size(); ++i) body[i] = static_cast<char>(rng());
    std::istringstream in(body);
    std::string error;
    std::unique_ptr<MobilityOcTree> t = MobilityOcTree::readMobilityTree(in, &error);
    if (t) {
      EXPECT_EQ(t->size(), tree.size());
    } else {
      EXPECT_FALSE(error.empty());
    }
  }
}

TEST(MobilityOcTree, EvidenceChangesCoverSplitAndMergedVoxels) {
  // The class grid re-sums only the columns in takeEvidenceChanges(): every column whose
  // evidence leaves changed must be in it, a merged voxel's whole extent when it is split or
  // merged by an occupancy update (which changes no evidence value).
  MobilityOcTree tree(0.1);
  addSlab(tree, 0, 0);
  const octomap::OcTreeKey first = tree.coordToKey(0.05, 0.05, 0.05);
  ColumnBox slab;
  slab.add(first[0], first[1], 16);
  EXPECT_TRUE(tree.takeEvidenceChanges() == slab);
  EXPECT_TRUE(tree.evidenceExtent() == slab);
  EXPECT_TRUE(tree.takeEvidenceChanges().empty());
  // One voxel seen free: its merged 2 x 2 x 2 parent is split (and not merged again).
  const octomap::OcTreeKey k = tree.coordToKey(0.55, 0.55, 0.05);
  ASSERT_EQ(tree.search(k, 15), tree.search(k));  // the voxel is part of a merged node
  ColumnBox parent;
  parent.add(k[0] & ~1u, k[1] & ~1u, 2);
  tree.applyOccupancy({mortonCode(k) << 1});
  EXPECT_NE(tree.search(k, 15), tree.search(k));
  EXPECT_TRUE(tree.takeEvidenceChanges() == parent);
  // Seen occupied again, it is back at the clamping bound and the eight merge again.
  tree.applyOccupancy({mortonCode(k) << 1 | 1u});
  EXPECT_EQ(tree.search(k, 15), tree.search(k));
  EXPECT_TRUE(tree.takeEvidenceChanges() == parent);
  EXPECT_TRUE(tree.evidenceExtent() == slab);  // splits and merges move no evidence
  tree.clear();
  EXPECT_TRUE(tree.evidenceExtent().empty());
  EXPECT_TRUE(tree.takeEvidenceChanges().empty());
}
