# Default PyBullet scenario of the probe wheel (sim.load_scenario(None) loads this file).
#
# A soil bin with three patches along the path, firm -> soft -> very soft (soils from the
# terramech library, configs/soils), the seed paper's probe wheel (R = 80 mm) pressed onto it by
# the limb under a constant normal load, rolled forward by the carriage and driven at a slip
# that follows the schedule. A camera fixed to the limb looks obliquely at the wheel's outer
# side face (the -y side). Units are in the key names (SI unless the name says deg / px / hz).
# Unknown keys are errors.
seed: 0
wheel: probe_wheel                # configs/wheels/<name>.yaml
soil_bin:
  start_x_m: -0.40                # bin from here (the wheel starts at x = 0) ...
  width_m: 0.40                   # ... across y in [-width/2, width/2]
  grid_m: 0.002                   # heightfield spacing along x (y uses lateral_grid_m)
  lateral_grid_m: 0.02
  tile_length_m: 0.10             # the bin is drawn as tiles; a rut refresh recreates only the tiles it changes
  patches:                        # contiguous, in travel order; colour is what the camera sees
    - {soil: hit_lss1_ding2015, from_m: -0.40, to_m: 0.50, colour_rgb: [84, 64, 47]}
    - {soil: shibly2005_dry_sand, from_m: 0.50, to_m: 1.00, colour_rgb: [178, 150, 104]}
    - {soil: dlr_mars_simulant, from_m: 1.00, to_m: 1.80, colour_rgb: [168, 86, 54]}
drive:
  duration_s: 45.0                # simulated time of the run
  carriage_speed_m_s: 0.03        # forward speed v of the carriage
  normal_load_n: 50.0             # load the limb starts with (the run starts settled under it)
  excitation: until_resolved      # load steps until k_eq, n, c, phi are resolved (or: verdict, only while go/no-go is open; optimal / optimal_until_resolved: the same, targets chosen by planner.excitation)
  load_step_fraction: 0.5         # the steps: baseline x (1 +- this); +-30 % left k_eq's 1-sigma at 4-6 %
  sinkage_floor_frac: 0.06        # the load rises where the probe sinks less than this x R (the camera needs a soil strip; 0: off)
  prior: generic                  # the onboard estimator's prior: generic (sand, c 800 Pa) or a class of configs/priors (sand, loam, clay, simulant, default)
  slip_schedule: [[0, 0.10], [8, 0.35], [15, 0.10], [23, 0.35], [30, 0.10], [38, 0.35], [45, 0.15]]  # [t_s, slip], linear between
  slip_control: schedule          # who sets the slip: schedule (the slip_schedule above) or limb (the setpoint's slip command, planner.SetpointConfig slip limits)
physics:
  rate_hz: 240                    # physics steps per second
  rebound_ratio: 0.2              # rear contact height / sinkage (theta2 from terramech.theta2_from_rebound)
  moving_mass_kg: 2.0             # wheel + vertical slide (gravity is compensated by the force controller)
  damping_ratio: 0.8              # of the vertical axis on the soil spring at the first patch's equilibrium
camera:
  rate_hz: 10                     # frames per second (the rut is refreshed at this rate)
  width_px: 640
  height_px: 480
  fov_deg: 45.0                   # vertical field of view
  distance_m: 0.30                # from the centre of the wheel's outer face
  elevation_deg: 25.0             # above the horizontal
  azimuth_deg: 8.0                # swung forward about the vertical (0 = square to the face)
  roll_deg: 0.0
view:                             # the wheel-plane view (the image after the homography)
  size_px: [860, 860]
  px_per_m: 4750.0                # wheel radius 380 px, as the detector's defaults expect
  radius_window_frac: 0.05        # detection.radius_px = R px_per_m (1 +- this)
