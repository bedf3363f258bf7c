# World generator. Loaded under the sim node's `world/`. The same seed and config give
# the same world. Terrain types come from terrain.yaml.
seed: 1
size_x: 100.0              # m
size_y: 100.0              # m
resolution: 0.25           # m, heightfield and ground-truth grid
hill_amplitude: 0.6        # m: at most ~5 deg, so that slopes shift the accelerator less than the terrain (terrain.yaml)
hill_wavelength: 40.0      # m
steep_mounds: 0            # mounds with flanks too steep to climb (their No-Gos would label any terrain low)
mound_height: 3.5          # m
mound_slope_deg: 36.0
patches: 45                # terrain patches
patch_warp: 4.0            # m, how far patch borders wander
flat_spawn_radius: 6.0     # m of gentle high-mobility ground around the origin
trees: 70
rocks: 50
single_type: ""            # e.g. "asphalt": one terrain type everywhere (tests)
