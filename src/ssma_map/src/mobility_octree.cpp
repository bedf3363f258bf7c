// Over 400 lines on purpose: this is the implementation of one class, MobilityOcTree, and
// its node (the node's evidence, the tree's sorted batch updates and pruning, its checked
// .ot/.bt file I/O). The three parts share the node layout and the tree's private members;
// split, they would only scatter one class over files.
#include "ssma_map/mobility_octree.h"

#include <algorithm>
#include <bitset>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <istream>
#include <iterator>
#include <ostream>
#include <sstream>

#include "ssma_map/morton.h"
#include "tree_walk.h"

namespace ssma_map {

static_assert(sizeof(MobilityOcTreeNode) == sizeof(octomap::OcTreeNode),
              "the class payload must fit in OcTreeNode's tail padding (16 bytes a node)");

// ---------------------------------------------------------------- node

void MobilityOcTreeNode::setEvidence(const std::array<float, kNumClasses>& ll, uint8_t sources) {
  const float best = std::max({ll[0], ll[1], ll[2]});
  for (int c = 0; c < kNumClasses; ++c) {
    const float d = std::min(best - ll[c], kMaxEvidenceDeficit);
    deficit_[c] = static_cast<uint8_t>(std::lround(d / kEvidenceStep));
  }
  sources_ = sources;
}

void MobilityOcTreeNode::updateOccupancyChildren() {
  OcTreeNode::updateOccupancyChildren();
  std::array<float, kNumClasses> sum{0, 0, 0};
  int n = 0;
  uint8_t sources = kSourceNone;
  for (int i = 0; i < 8; ++i) {
    const auto* child = static_cast<const MobilityOcTreeNode*>(children[i]);
    if (!child || !child->hasEvidence()) continue;
    for (int c = 0; c < kNumClasses; ++c) sum[c] -= child->deficit_[c];
    sources |= child->sources_;
    ++n;
  }
  if (n == 0) {
    clearEvidence();
    return;
  }
  for (float& s : sum) s *= kEvidenceStep / n;
  setEvidence(sum, sources);
}

std::ostream& MobilityOcTreeNode::writeData(std::ostream& s) const {
  s.write(reinterpret_cast<const char*>(&value), sizeof(value));
  s.write(reinterpret_cast<const char*>(deficit_.data()), kNumClasses);
  s.write(reinterpret_cast<const char*>(&sources_), 1);
  return s;
}

std::istream& MobilityOcTreeNode::readData(std::istream& s) {
  s.read(reinterpret_cast<char*>(&value), sizeof(value));
  s.read(reinterpret_cast<char*>(deficit_.data()), kNumClasses);
  s.read(reinterpret_cast<char*>(&sources_), 1);
  return s;
}

// ---------------------------------------------------------------- tree

MobilityOcTree::StaticMemberInitializer::StaticMemberInitializer() {
  auto* tree = new MobilityOcTree(0.1);
  tree->clearKeyRays();
  octomap::AbstractOcTree::registerTreeType(tree);
}

MobilityOcTree::StaticMemberInitializer MobilityOcTree::mobility_tree_member_init_;

MobilityOcTree::MobilityOcTree(double resolution) : OccupancyOcTreeBase<MobilityOcTreeNode>(resolution) {
  mobility_tree_member_init_.ensureLinking();
}

bool MobilityOcTree::isNodeCollapsible(const MobilityOcTreeNode* node) const {
  if (!nodeChildExists(node, 0)) return false;
  const MobilityOcTreeNode* first = getNodeChild(node, 0);
  if (nodeHasChildren(first)) return false;
  std::array<uint8_t, kNumClasses> lo = first->deficit_, hi = first->deficit_;
  for (unsigned i = 1; i < 8; ++i) {
    if (!nodeChildExists(node, i)) return false;
    const MobilityOcTreeNode* c = getNodeChild(node, i);
    // Occupancy compared exactly, as OctoMap does: equal values occur at the clamping bounds.
    if (nodeHasChildren(c) || c->value != first->value || c->sources_ != first->sources_) return false;
    for (int k = 0; k < kNumClasses; ++k) {
      lo[k] = std::min(lo[k], c->deficit_[k]);
      hi[k] = std::max(hi[k], c->deficit_[k]);
      if (static_cast<unsigned>(hi[k] - lo[k]) > evidence_tolerance_) return false;
    }
  }
  return true;
}

bool MobilityOcTree::pruneNode(MobilityOcTreeNode* node) {
  if (!isNodeCollapsible(node)) return false;
  node->copyData(*getNodeChild(node, 0));
  // The mean keeps the merged evidence unbiased when the children differed within tolerance.
  if (node->hasEvidence()) node->updateOccupancyChildren();
  for (unsigned i = 0; i < 8; ++i) deleteNodeChild(node, i);
  delete[] node->children;
  node->children = nullptr;
  return true;
}

bool MobilityOcTree::finishInner(MobilityOcTreeNode* node, bool evidence_changed) {
  if (pruneNode(node)) return true;
  // Occupancy batches only create evidence-free children or expand a merged node into copies of
  // itself, so the children's mean evidence is unchanged and only occupancy needs redoing.
  if (evidence_changed)
    node->updateOccupancyChildren();
  else
    node->OcTreeNode::updateOccupancyChildren();
  return false;
}

// One walk over a Morton-sorted batch: the items under each child form a contiguous range,
// so the shared part of their paths is visited once. Inner nodes on the way back are
// re-aggregated (or pruned), which is what OctoMap's non-lazy updateNode does per key.
template <class Op>
void MobilityOcTree::applySorted(MobilityOcTreeNode* node, unsigned depth, bool created, const typename Op::Item* begin,
                                 const typename Op::Item* end, Op& op) {
  if (depth == tree_depth) {
    for (const typename Op::Item* it = begin; it != end; ++it) op.leaf(node, *it);
    if (Op::kChangesEvidence) {
      const octomap::OcTreeKey k = op.key(*begin);
      evidence_changed_.add(k[0], k[1], 1);
      evidence_extent_.add(k[0], k[1], 1);
    }
    return;
  }
  if (!nodeHasChildren(node) && !created) {
    // A pruned leaf: leave it whole when no item would change it (e.g. free space that
    // is already at the clamping bound and is seen free again).
    if (op.unchanged(node, begin, end)) return;
    if (node->hasEvidence()) noteEvidenceChange(op.key(*begin), depth);  // its columns sum new leaves
    expandNode(node);
  }
  const typename Op::Item* it = begin;
  while (it != end) {
    const unsigned child = op.child(*it, depth);
    const typename Op::Item* group_end = it + 1;
    while (group_end != end && op.child(*group_end, depth) == child) ++group_end;
    bool child_created = false;
    MobilityOcTreeNode* c;
    if (nodeChildExists(node, child)) {
      c = getNodeChild(node, child);
    } else if (!op.creates(it, group_end)) {
      it = group_end;
      continue;
    } else {
      c = createNodeChild(node, child);
      child_created = true;
    }
    applySorted(c, depth + 1, child_created, it, group_end, op);
    it = group_end;
  }
  if (finishInner(node, Op::kChangesEvidence) && node->hasEvidence()) noteEvidenceChange(op.key(*begin), depth);
}

void MobilityOcTree::noteEvidenceChange(const octomap::OcTreeKey& inside, unsigned depth) {
  const unsigned size = 1u << (tree_depth - depth), mask = ~(size - 1u);
  evidence_changed_.add(inside[0] & mask, inside[1] & mask, size);
}

void MobilityOcTree::clear() {
  OccupancyOcTreeBase<MobilityOcTreeNode>::clear();
  evidence_extent_ = evidence_changed_ = ColumnBox();
}

namespace {

struct OccupancyOp {
  using Item = uint64_t;
  static constexpr bool kChangesEvidence = false;
  float hit, miss, lo, hi;
  const Item* base = nullptr;      // first item of the batch
  const uint32_t* hits = nullptr;  // hits[i]: hits among the first i items; null: misses create too
  unsigned child(Item v, unsigned depth) const { return mortonChild(v, depth, 1); }
  octomap::OcTreeKey key(Item v) const { return mortonKey(v >> 1); }
  bool creates(const Item* b, const Item* e) const { return !hits || hits[e - base] != hits[b - base]; }
  void leaf(MobilityOcTreeNode* n, Item v) const {
    const float x = n->getLogOdds() + ((v & 1u) ? hit : miss);
    n->setLogOdds(std::min(std::max(x, lo), hi));
  }
  bool unchanged(const MobilityOcTreeNode* n, const Item* b, const Item* e) const {
    const float x = n->getLogOdds();
    const bool at_hi = x >= hi, at_lo = x <= lo;
    if (!at_hi && !at_lo) return false;
    for (const Item* i = b; i != e; ++i)
      if (((*i & 1u) != 0) != at_hi) return false;
    return true;
  }
};

struct EvidenceOp {
  using Item = EvidenceUpdate;
  static constexpr bool kChangesEvidence = true;
  EvidenceRule rule;
  float lo, hi;
  unsigned child(const Item& u, unsigned depth) const { return mortonChild(u.code, depth, 0); }
  octomap::OcTreeKey key(const Item& u) const { return mortonKey(u.code); }
  bool creates(const Item*, const Item*) const { return true; }
  bool unchanged(const MobilityOcTreeNode*, const Item*, const Item*) const { return false; }
  void leaf(MobilityOcTreeNode* n, const Item& u) const {
    const std::array<float, kNumClasses> old = n->evidence();
    float w = 1.0f;
    if (u.source == kSourceVisual && (n->sources() & kSourceProprio)) w = rule.visual_on_proprio_scale;
    std::array<float, kNumClasses> x;
    for (int c = 0; c < kNumClasses; ++c) x[c] = old[c] + w * u.log_ratio[c];
    const float best = std::max({x[0], x[1], x[2]});
    for (int c = 0; c < kNumClasses; ++c) {
      x[c] -= best;
      // Visual evidence saturates early: it may keep what proprioception established but
      // cannot by itself make a class less likely than visual_clamp below the best.
      const float floor = u.source == kSourceVisual ? std::min(old[c], -rule.visual_clamp) : -rule.class_clamp;
      x[c] = std::max(x[c], std::max(floor, -rule.class_clamp));
    }
    n->setEvidence(x, static_cast<uint8_t>(n->sources() | u.source));
    if (u.source == kSourceProprio && rule.proprio_occupancy_log_odds != 0.0f) {
      // The vehicle stood here, so the voxel is solid ground.
      n->setLogOdds(std::min(std::max(n->getLogOdds() + rule.proprio_occupancy_log_odds, lo), hi));
    }
  }
};

}  // namespace

void MobilityOcTree::applyOccupancy(const std::vector<uint64_t>& sorted, bool misses_create) {
  if (sorted.empty()) return;
  OccupancyOp op{prob_hit_log, prob_miss_log, clamping_thres_min, clamping_thres_max};
  if (!misses_create) {
    hit_prefix_.resize(sorted.size() + 1);
    hit_prefix_[0] = 0;
    for (size_t i = 0; i < sorted.size(); ++i)
      hit_prefix_[i + 1] = hit_prefix_[i] + static_cast<uint32_t>(sorted[i] & 1u);
    op.base = sorted.data();
    op.hits = hit_prefix_.data();
    if (!root && hit_prefix_.back() == 0) return;  // misses only, into an empty tree: nothing to lower
  }
  bool created = false;
  if (!root) {
    root = new MobilityOcTreeNode();
    ++tree_size;
    size_changed = true;
    created = true;
  }
  applySorted(root, 0, created, sorted.data(), sorted.data() + sorted.size(), op);
}

void MobilityOcTree::applyEvidence(const std::vector<EvidenceUpdate>& sorted, const EvidenceRule& rule) {
  if (sorted.empty()) return;
  bool created = false;
  if (!root) {
    root = new MobilityOcTreeNode();
    ++tree_size;
    size_changed = true;
    created = true;
  }
  EvidenceOp op{rule, clamping_thres_min, clamping_thres_max};
  applySorted(root, 0, created, sorted.data(), sorted.data() + sorted.size(), op);
}

// ---------------------------------------------------------------- file I/O

namespace {

const char* kOtHeader = "# Octomap OcTree file";
const char* kBtHeader = "# Octomap OcTree binary file";
const char* kChecksumTag = "# ssma_map fnv1a64";
// A .ot header is a few short lines: a file without its 'data' line this early is no .ot.
constexpr size_t kMaxHeaderBytes = 4096;
// Node data bytes per node: MobilityOcTreeNode::writeData (4 + 3 + 1) and the child bits (1).
constexpr size_t kNodeBytes = 9;
// m: what a map file may plausibly hold (the config allows 0.01 to 2); outside it OctoMap's
// key arithmetic loses meaning.
constexpr double kMinResolution = 1e-3, kMaxResolution = 100.0;

// std::getline within `budget` bytes (spent as it reads): false at the end of the stream or
// when the budget runs out before the newline.
bool readHeaderLine(std::istream& s, std::string& line, size_t& budget) {
  line.clear();
  for (int c; budget > 0 && (c = s.get()) != std::char_traits<char>::eof();) {
    --budget;
    if (c == '\n') return true;
    line.push_back(static_cast<char>(c));
  }
  return false;
}

// Whole-string parses: "12abc", "-3", "1e999" or an empty string are refused.
bool parseCount(const std::string& text, unsigned long long* out) {
  if (text.empty() || text.find_first_not_of("0123456789") != std::string::npos || text.size() > 19) return false;
  *out = std::stoull(text);
  return true;
}

bool parseHex64(const std::string& text, uint64_t* out) {
  if (text.empty() || text.size() > 16 || text.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos)
    return false;
  *out = std::stoull(text, nullptr, 16);
  return true;
}

bool parseDouble(const std::string& text, double* out) {
  char* end = nullptr;
  errno = 0;
  *out = std::strtod(text.c_str(), &end);
  return !text.empty() && end == text.c_str() + text.size() && errno == 0 && std::isfinite(*out);
}

uint64_t fnv1a64(const std::string& bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

bool MobilityOcTree::readNodesChecked(MobilityOcTreeNode* node, unsigned depth, std::istream& s) {
  node->readData(s);
  char bits_char = 0;
  s.read(&bits_char, 1);
  if (!s) return false;
  // Reject what a writer of this type never produces: non-finite occupancy, unknown source
  // bits, evidence that is not normalised to a best class, children below the leaf level.
  if (!std::isfinite(node->value) || std::fabs(node->value) > 1e3f) return false;
  if (node->sources_ > (kSourceVisual | kSourceProprio)) return false;
  const uint8_t min_deficit = std::min({node->deficit_[0], node->deficit_[1], node->deficit_[2]});
  const uint8_t max_deficit = std::max({node->deficit_[0], node->deficit_[1], node->deficit_[2]});
  if (node->hasEvidence() ? min_deficit != 0 : max_deficit != 0) return false;
  const std::bitset<8> children(static_cast<unsigned char>(bits_char));
  if (children.any() && depth == tree_depth) return false;
  for (unsigned i = 0; i < 8; ++i) {
    if (!children[i]) continue;
    if (!readNodesChecked(createNodeChild(node, i), depth + 1, s)) return false;
  }
  return true;
}

std::istream& MobilityOcTree::readData(std::istream& s) {
  if (root) {  // as OctoMap: reading needs an empty tree
    s.setstate(std::ios::failbit);
    return s;
  }
  root = new MobilityOcTreeNode();
  tree_size = 1;
  size_changed = true;
  if (!readNodesChecked(root, 0, s)) {
    clear();
    s.setstate(std::ios::failbit);
    return s;
  }
  tree_size = calcNumNodes();
  detail::forEachLeaf(*this, true, [&](const MobilityOcTreeNode*, const octomap::OcTreeKey& k, unsigned size) {
    evidence_extent_.add(k[0], k[1], size);
  });
  evidence_changed_ = evidence_extent_;
  return s;
}

bool MobilityOcTree::writeOccupancyBinary(std::ostream& s) const {
  s << kBtHeader << "\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n";
  s << "id OcTree\n"
    << "size " << size() << "\n"
    << "res " << getResolution() << "\n"
    << "data\n";
  writeBinaryData(s);
  return static_cast<bool>(s);
}

bool MobilityOcTree::writeMobilityTree(std::ostream& s) const {
  std::ostringstream data;
  writeData(data);
  const std::string bytes = data.str();
  s << kOtHeader << "\n# (feel free to add / change comments, but leave the first line as it is!)\n";
  s << kChecksumTag << " " << std::hex << std::setw(16) << std::setfill('0') << fnv1a64(bytes) << std::dec << " bytes "
    << bytes.size() << "\n";
  s << "id " << getTreeType() << "\n"
    << "size " << size() << "\n";
  s << "res " << std::setprecision(17) << getResolution() << "\n"
    << "data\n";
  s.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return static_cast<bool>(s);
}

std::unique_ptr<MobilityOcTree> MobilityOcTree::readMobilityTree(std::istream& s, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return std::unique_ptr<MobilityOcTree>();
  };
  // Nothing the header claims is believed until it is checked against what follows it:
  // lines are read within a byte budget, numbers parsed whole and bounded, and the node
  // count compared with the bytes of node data before any node is allocated.
  size_t budget = kMaxHeaderBytes;
  std::string line;
  if (!readHeaderLine(s, line, budget)) {
    if (s.eof() && line.empty()) return fail("the file is empty");
    return fail("not an OctoMap .ot file (no header line in the first " + std::to_string(kMaxHeaderBytes) + " bytes)");
  }
  if (line.compare(0, std::string(kBtHeader).size(), kBtHeader) == 0)
    return fail(
        "an OctoMap binary (.bt) file: it holds occupancy only, without classes; load the .ot file "
        "saved beside it");
  if (line.compare(0, std::string(kOtHeader).size(), kOtHeader) != 0)
    return fail("not an OctoMap .ot file (first line is not '" + std::string(kOtHeader) + "')");
  std::string id;
  double res = 0.0;
  unsigned long long size = 0, bytes = 0;
  bool have_size = false, have_res = false, have_checksum = false, have_data = false;
  uint64_t checksum = 0;
  while (readHeaderLine(s, line, budget)) {
    std::istringstream ls(line);
    std::string key, value;
    ls >> key >> value;
    if (line.compare(0, std::string(kChecksumTag).size(), kChecksumTag) == 0) {
      std::string word, count;
      std::istringstream cs(line.substr(std::string(kChecksumTag).size()));
      cs >> value >> word >> count;
      if (word != "bytes" || !parseHex64(value, &checksum) || !parseCount(count, &bytes))
        return fail("malformed checksum line '" + line + "'");
      have_checksum = true;
    } else if (key.empty() || key[0] == '#') {
      continue;
    } else if (key == "id") {
      id = value;
    } else if (key == "size") {
      if (!parseCount(value, &size)) return fail("node count '" + value + "' in the header is not a number");
      have_size = true;
    } else if (key == "res") {
      if (!parseDouble(value, &res)) return fail("resolution '" + value + "' in the header is not a number");
      have_res = true;
    } else if (key == "data") {
      have_data = true;
      break;
    }
  }
  if (!have_data) {
    if (budget == 0)
      return fail("no 'data' line in the first " + std::to_string(kMaxHeaderBytes) + " bytes (not a .ot header)");
    return fail("header ends before 'data' (truncated file?)");
  }
  if (id != "MobilityOcTree") return fail("tree type is '" + id + "', expected 'MobilityOcTree'");
  if (!have_res || !(res >= kMinResolution && res <= kMaxResolution)) {
    std::ostringstream why;
    why << "resolution " << res << " m in the header is outside " << kMinResolution << " to " << kMaxResolution << " m";
    return fail(have_res ? why.str() : "header has no resolution ('res')");
  }
  if (!have_size) return fail("header has no node count ('size')");
  const std::string data((std::istreambuf_iterator<char>(s)), std::istreambuf_iterator<char>());
  if (have_checksum && data.size() != bytes)
    return fail("node data is " + std::to_string(data.size()) + " bytes, header says " + std::to_string(bytes) +
                " (truncated file?)");
  if (have_checksum && fnv1a64(data) != checksum) return fail("checksum mismatch (corrupt file)");
  if (size != data.size() / kNodeBytes || data.size() % kNodeBytes != 0)
    return fail("header says " + std::to_string(size) + " nodes (" + std::to_string(kNodeBytes) +
                " bytes each), the node data is " + std::to_string(data.size()) + " bytes (truncated file?)");
  auto tree = std::make_unique<MobilityOcTree>(res);
  if (size == 0) return tree;
  std::istringstream ds(data);
  if (!tree->readData(ds)) return fail("node data is truncated or malformed");
  if (ds.peek() != std::char_traits<char>::eof()) return fail("trailing bytes after the node data");
  if (tree->size() != size)
    return fail("read " + std::to_string(tree->size()) + " nodes, header says " + std::to_string(size));
  return tree;
}

}  // namespace ssma_map
