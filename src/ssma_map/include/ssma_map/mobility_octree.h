// MobilityOcTree: an OctoMap occupancy tree whose nodes also carry mobility-class evidence
// (low, medium, high), in the pattern of OctoMap's ColorOcTree. Pruning, the .ot file
// format (AbstractOcTree::read creates the type by name) and the .bt occupancy export work
// for it.
#pragma once

#include <octomap/OccupancyOcTreeBase.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

namespace ssma_map {

/// Number of mobility classes: 0 low, 1 medium, 2 high.
constexpr int kNumClasses = 3;
/// Evidence quantum in nats: the stored deficits are multiples of it.
constexpr float kEvidenceStep = 1.0f / 32.0f;
/// Largest representable deficit (255 quanta, about 7.97 nats).
constexpr float kMaxEvidenceDeficit = 255 * kEvidenceStep;

/// Which sensor has contributed class evidence to a node (bit flags).
enum EvidenceSource : uint8_t { kSourceNone = 0, kSourceVisual = 1, kSourceProprio = 2 };

/// A voxel: OctoMap occupancy (float log-odds) plus the class evidence, stored as the
/// log-likelihood of each class relative to the most likely one ("deficit", >= 0, in
/// kEvidenceStep units). Four bytes of payload fit in the tail padding of OcTreeNode,
/// so a node costs 16 bytes, the same as a plain OcTree node.
class MobilityOcTreeNode : public octomap::OcTreeNode {
 public:
  friend class MobilityOcTree;

  MobilityOcTreeNode() : OcTreeNode() {}
  /// Not copyable: OcTreeDataNode's copy would clone the children as base-class nodes.
  MobilityOcTreeNode(const MobilityOcTreeNode& rhs) = delete;
  MobilityOcTreeNode& operator=(const MobilityOcTreeNode&) = delete;

  /// Exact equality of occupancy and evidence (OctoMap's default pruning test).
  bool operator==(const MobilityOcTreeNode& rhs) const {
    return rhs.value == value && rhs.deficit_ == deficit_ && rhs.sources_ == sources_;
  }
  /// Copies occupancy and evidence, not the children (used by expandNode/pruneNode).
  void copyData(const MobilityOcTreeNode& from) {
    OcTreeNode::copyData(from);
    deficit_ = from.deficit_;
    sources_ = from.sources_;
  }

  /// True when some sensor has contributed class evidence to this voxel.
  bool hasEvidence() const { return sources_ != kSourceNone; }
  /// EvidenceSource bits of the sensors that contributed.
  uint8_t sources() const { return sources_; }
  /// Log-likelihood of each class relative to the best one, in nats (<= 0; all 0 without evidence).
  std::array<float, kNumClasses> evidence() const {
    return {-deficit_[0] * kEvidenceStep, -deficit_[1] * kEvidenceStep, -deficit_[2] * kEvidenceStep};
  }
  /// Raw deficits in kEvidenceStep units (what the file stores).
  const std::array<uint8_t, kNumClasses>& deficits() const { return deficit_; }
  /// Sets the evidence from log-likelihoods (any offset; normalised and quantised here).
  void setEvidence(const std::array<float, kNumClasses>& log_likelihood, uint8_t sources);
  /// Removes the class evidence, keeping occupancy.
  void clearEvidence() {
    deficit_ = {0, 0, 0};
    sources_ = kSourceNone;
  }

  /// Inner nodes: occupancy is the children's maximum (as OctoMap), evidence the mean of the
  /// children that carry some, sources the union. Called by OctoMap's update code through
  /// the NODE template parameter, so it replaces OcTreeNode::updateOccupancyChildren.
  void updateOccupancyChildren();

  /// .ot payload: occupancy float, 3 deficit bytes, 1 source byte.
  std::istream& readData(std::istream& s);
  std::ostream& writeData(std::ostream& s) const;

 protected:
  std::array<uint8_t, kNumClasses> deficit_{{0, 0, 0}};
  uint8_t sources_ = kSourceNone;
};

/// One class-evidence update of one voxel, for MobilityOcTree::applyEvidence.
struct EvidenceUpdate {
  uint64_t code;                             //!< Morton code of the voxel key (morton.h)
  std::array<float, kNumClasses> log_ratio;  //!< weighted log(p_c / prior_c), nats
  EvidenceSource source;                     //!< who observed it
};

/// A rectangle of (x, y) key columns, bounds inclusive; empty while x0 > x1.
struct ColumnBox {
  unsigned x0 = 0xffffffffu, y0 = 0xffffffffu, x1 = 0, y1 = 0;
  bool empty() const { return x0 > x1; }
  /// Grows the box over the `size` x `size` columns from (kx, ky).
  void add(unsigned kx, unsigned ky, unsigned size) {
    x0 = std::min(x0, kx), y0 = std::min(y0, ky);
    x1 = std::max(x1, kx + size - 1), y1 = std::max(y1, ky + size - 1);
  }
  bool operator==(const ColumnBox& o) const { return x0 == o.x0 && y0 == o.y0 && x1 == o.x1 && y1 == o.y1; }
};

/// Limits applied when evidence is added; see MobilityMap's fusion rules.
struct EvidenceRule {
  float class_clamp = 7.0f;                  //!< nats: no class falls further behind the best
  float visual_clamp = 2.0f;                 //!< nats: visual evidence alone is never more certain
  float visual_on_proprio_scale = 0.1f;      //!< visual weight multiplier on proprio-observed voxels
  float proprio_occupancy_log_odds = 0.85f;  //!< the vehicle stood on the voxel: occupancy added
};

/// The octree. Batched updates walk the tree once per Morton-sorted batch and leave inner
/// nodes consistent (occupancy, evidence, pruning) without a full updateInnerOccupancy().
class MobilityOcTree : public octomap::OccupancyOcTreeBase<MobilityOcTreeNode> {
 public:
  /// An empty tree at `resolution` metres.
  explicit MobilityOcTree(double resolution);
  MobilityOcTree(const MobilityOcTree&) = delete;  // OctoMap's deep copy slices derived nodes
  MobilityOcTree& operator=(const MobilityOcTree&) = delete;

  /// Factory hook of AbstractOcTree::read.
  MobilityOcTree* create() const override { return new MobilityOcTree(resolution); }
  /// The id written into .ot headers.
  std::string getTreeType() const override { return "MobilityOcTree"; }

  /// Children may be merged when all eight are leaves with equal occupancy and sources and
  /// class deficits within `evidence_tolerance` quanta of each other.
  bool isNodeCollapsible(const MobilityOcTreeNode* node) const override;
  /// Merges collapsible children; the parent takes their mean evidence.
  bool pruneNode(MobilityOcTreeNode* node) override;
  /// Tolerance (in kEvidenceStep quanta) of the pruning comparison; 0 = exact.
  void setEvidenceTolerance(unsigned quanta) { evidence_tolerance_ = quanta; }

  /// Checked replacement of OcTreeBaseImpl::readData: stops at a truncated or malformed
  /// stream (failbit set, tree cleared) instead of recursing on garbage.
  std::istream& readData(std::istream& s) override;

  /// Applies occupancy updates: `sorted` holds (mortonCode << 1 | hit) sorted ascending,
  /// each key at most once. Saturated pruned regions are not expanded. With
  /// `misses_create` false a miss only updates a voxel that exists (in a pruned node it
  /// still expands it); a hit always creates its voxel.
  void applyOccupancy(const std::vector<uint64_t>& sorted, bool misses_create = true);
  /// Applies class evidence under `rule`; `sorted` is ordered by code (updates of the same
  /// voxel are applied one after the other).
  void applyEvidence(const std::vector<EvidenceUpdate>& sorted, const EvidenceRule& rule);

  /// Removes every node and resets the evidence bookkeeping below (hides OctoMap's clear()).
  void clear();
  /// The columns holding class evidence: the box of every voxel that ever received some since the
  /// tree was cleared or read (evidence is never removed from a voxel, only merged or split).
  const ColumnBox& evidenceExtent() const { return evidence_extent_; }
  /// The columns whose evidence-carrying leaves changed (new evidence, a merge or a split of a
  /// voxel with evidence) since the last call, and resets that box. A column outside it sums
  /// the same leaves in the same order as before, so its class grid cell is unchanged.
  ColumnBox takeEvidenceChanges() {
    const ColumnBox b = evidence_changed_;
    evidence_changed_ = ColumnBox();
    return b;
  }

  /// Writes the occupancy as an OctoMap .bt stream with id "OcTree", so octovis and the
  /// octomap tools open it. Const: unlike writeBinary() it does not alter the tree.
  bool writeOccupancyBinary(std::ostream& s) const;

  /// Reads a .ot stream written by writeMobilityTree; returns nullptr and fills `error` when
  /// the header, checksum, node data or node count is wrong. Sizes in the header are not
  /// trusted: it must end within 4 KiB, the resolution lie in [1 mm, 100 m] and the node count
  /// match the bytes of node data (9 a node) before any node is created, so a damaged or
  /// hostile file costs at most its own size in memory. A .bt file is refused as such.
  static std::unique_ptr<MobilityOcTree> readMobilityTree(std::istream& s, std::string* error);
  /// Writes the tree (.ot, AbstractOcTree format plus a checksum comment in the header).
  bool writeMobilityTree(std::ostream& s) const;

 protected:
  template <class Op>
  void applySorted(MobilityOcTreeNode* node, unsigned depth, bool created, const typename Op::Item* begin,
                   const typename Op::Item* end, Op& op);
  bool readNodesChecked(MobilityOcTreeNode* node, unsigned depth, std::istream& s);
  /// Prunes `node` or re-aggregates it from its children; true when pruned.
  bool finishInner(MobilityOcTreeNode* node, bool evidence_changed);

  void noteEvidenceChange(const octomap::OcTreeKey& inside, unsigned depth);

  unsigned evidence_tolerance_ = 2;
  ColumnBox evidence_extent_, evidence_changed_;
  std::vector<uint32_t> hit_prefix_;

  /// Registers the type with AbstractOcTree once, so .ot files of it can be read by name.
  class StaticMemberInitializer {
   public:
    StaticMemberInitializer();
    void ensureLinking() {}
  };
  static StaticMemberInitializer mobility_tree_member_init_;
};

}  // namespace ssma_map
