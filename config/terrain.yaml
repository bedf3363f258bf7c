# Terrain types of the SSMA world: two per mobility class (paper section II.A).
# Each patch of the world draws its parameters uniformly from its type's ranges.
#   friction               tyre-ground friction coefficient mu
#   roughness_granularity  m, spatial wavelength of the micro-roughness under the wheels
#   roughness_amplitude    m, peak height of that micro-roughness
#   sinkage                m, how deep a wheel sinks at most (0 = hard ground)
#   rolling_resistance     rolling-resistance coefficient at full sinkage
#   look                   camera appearance: pattern (asphalt, grass, gravel, sand, mud, snow),
#                          base/secondary colour (linear RGB 0-1), pattern scale (m)
# Paper ranges: low mobility mu < 0.3 and deformable; medium 0.3 < mu < 0.7, granularity
# 0.01-0.2 m, amplitude 0.02-0.3 m; high mu > 0.7, granularity < 0.01 m, amplitude < 0.02 m.
# Calibrated so that each class makes the labeler (learning.yaml, eq. 1-5) give its own
# label. The motor pushes at most ~520 N (11 N m x 9 x 0.9 / 0.17 m), 0.38 of the weight;
# the accelerator at cruise is about the rolling-resistance force over that:
#   low     traction (mu x weight) below the rolling resistance of a wheel settled in its
#           rut: the vehicle digs in and stops (No-Go, low);
#   medium  rolling resistance 0.18-0.26: accelerator 0.5-0.7 on the flat, above eq. 4's
#           half threshold of 0.4 (medium) and short of eq. 3's 0.8;
#   high    0.012-0.028: accelerator < 0.1 (high).
# Measured on 6 camera-less worlds of 300 s (seeds 41-46) with world.yaml's gentle hills and
# the obstacle-avoiding driver: windows on low / medium / high ground get their ground's
# label 90 / 93 / 92 % of the time (51 % on average before: medium rolling resistance
# 0.04-0.09, hills of 2.5 m, a driver that ran into trees).
terrain_types:
  - name: mud
    mobility: low
    friction: [0.12, 0.20]
    roughness_granularity: [0.08, 0.18]
    roughness_amplitude: [0.010, 0.020]
    sinkage: [0.08, 0.12]
    rolling_resistance: [0.30, 0.45]
    look: {pattern: mud, base_color: [0.23, 0.16, 0.09], secondary_color: [0.12, 0.08, 0.05], pattern_scale: 0.8}
  - name: snow
    mobility: low
    friction: [0.20, 0.28]
    roughness_granularity: [0.10, 0.20]
    roughness_amplitude: [0.008, 0.016]
    sinkage: [0.05, 0.09]
    rolling_resistance: [0.50, 0.70]
    look: {pattern: snow, base_color: [0.88, 0.90, 0.95], secondary_color: [0.70, 0.75, 0.85], pattern_scale: 1.2}
  - name: gravel
    mobility: medium
    friction: [0.45, 0.65]
    roughness_granularity: [0.02, 0.06]
    roughness_amplitude: [0.025, 0.045]
    sinkage: [0.0, 0.0]
    rolling_resistance: [0.18, 0.24]
    look: {pattern: gravel, base_color: [0.45, 0.43, 0.40], secondary_color: [0.28, 0.27, 0.25], pattern_scale: 0.06}
  - name: tall_grass
    mobility: medium
    friction: [0.35, 0.55]
    roughness_granularity: [0.08, 0.20]
    roughness_amplitude: [0.030, 0.060]
    sinkage: [0.0, 0.0]
    rolling_resistance: [0.20, 0.26]
    look: {pattern: grass, base_color: [0.30, 0.42, 0.12], secondary_color: [0.50, 0.48, 0.20], pattern_scale: 0.25}
  - name: asphalt
    mobility: high
    friction: [0.85, 1.00]
    roughness_granularity: [0.002, 0.006]
    roughness_amplitude: [0.001, 0.003]
    sinkage: [0.0, 0.0]
    rolling_resistance: [0.012, 0.018]
    look: {pattern: asphalt, base_color: [0.18, 0.18, 0.19], secondary_color: [0.30, 0.30, 0.31], pattern_scale: 0.03}
  - name: packed_dirt
    mobility: high
    friction: [0.75, 0.90]
    roughness_granularity: [0.004, 0.009]
    roughness_amplitude: [0.003, 0.008]
    sinkage: [0.0, 0.0]
    rolling_resistance: [0.018, 0.028]
    look: {pattern: sand, base_color: [0.55, 0.42, 0.28], secondary_color: [0.45, 0.34, 0.22], pattern_scale: 0.4}
