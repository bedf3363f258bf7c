// Saves a world's ground truth next to a run: class and terrain-type grids as PNG, and
// a YAML with origin, resolution and legends (map_server's layout: top row = max y).
#pragma once

#include <string>

#include "ssma_sim/world.h"

namespace ssma_sim {

/// Writes into `dir` (created if missing):
///   terrain_class.png       8-bit, class id per cell (0 low, 1 medium, 2 high, 100 obstacle)
///   terrain_class_color.png the same for people: red low, yellow medium, green high, black obstacle
///   terrain_type.png        8-bit, terrain type index per cell
///   terrain.yaml            origin, resolution, size, seed, fingerprint, legends
/// Each file is written to a temporary name and renamed, so readers never see half a file.
/// Throws std::runtime_error naming the file that could not be written.
void saveGroundTruth(const World& world, const std::string& dir);

}  // namespace ssma_sim
