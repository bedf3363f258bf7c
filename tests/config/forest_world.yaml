# A flat high-mobility forest: the driver must steer around 400 trees and 150 rocks.
seed: 11
size_x: 100.0
size_y: 100.0
resolution: 0.25
hill_amplitude: 0.0
hill_wavelength: 40.0
steep_mounds: 0
mound_height: 0.0
mound_slope_deg: 36.0
patches: 12
patch_warp: 4.0
flat_spawn_radius: 6.0
trees: 400
rocks: 150
single_type: "asphalt"
