# Closed-loop study (wheelsink sweep configs/studies/closed_loop.yaml): the whole chain (scene,
# vision, filter, estimator, soil-change detector, planner, setpoint) off the default scenario.
# 40 runs with random seeds: three patches of random library soils in random order, a random
# camera pose, start load, carriage speed and slip schedule. Scored per run and patch (report.html,
# a table on stdout): 2-sigma coverage, tolerances, verdicts against the verdict from the true
# soil, P(go) reliability, and the soil changes (seam delay in frames, spurious segments, travel
# after a seam until the verdict is the new soil's).
# A patch is scored with the estimate the chain made from its own samples (sim.loop._patch_estimate):
# one it did not measure (the camera lost the soil line, a change went unseen) has none and is
# UNKNOWN without a P(go), as is a suspect estimate (learned noise > 10x nominal,
# planner.onboard.suspect_reasons); the reliability diagram counts the patches with a P(go).
#
# Soils for the probe rover (planner.PassabilityModel(load_rover("probe_rover")).predict(soil),
# margin = smallest relative margin; -1.5 is the floor where the wheel's capacity is exceeded):
#   GO     hit_lss1_ding2015 +0.151, wong2008_north_gower_clayey_loam +0.441,
#          wong2008_heavy_clay_wes +0.050, wong2008_lean_clay_wes +0.026
#   NO_GO  azimi2013_sand -1.5, dlr_mars_simulant -1.5, lunar_nominal_ding2015 -1.5,
#          mars_simulant_zhou2023 -1.5, shibly2005_clayey_soil -0.747, shibly2005_dry_sand -1.5,
#          shibly2005_sandy_loam -1.5, wong2008_clayey_soil_thailand_38 -0.747,
#          wong2008_clayey_soil_thailand_55 -1.5, wong2008_dry_sand_lll -1.5,
#          wong2008_grenville_loam -1.039, wong2008_lete_sand -1.106, wong2008_rubicon_sandy_loam -0.677,
#          wong2008_sandy_loam_lll_15 -1.5, wong2008_sandy_loam_lll_22 -0.261,
#          wong2008_sandy_loam_michigan_11 -1.5, wong2008_sandy_loam_michigan_23 -0.192,
#          wong2008_snow_us -2.333, wong2008_upland_sandy_loam -0.402, wong_reece1967_compact_sand -1.5,
#          wong_reece1967_loose_sand -1.5
# Left out: wong2008_snow_us (the probe wheel carries at most 12 N on it: the scenario refuses any
# start load here), wong2008_heavy_clay_wes and wong2008_lean_clay_wes (the wheel sinks < 0.1 mm at
# 90 N: nothing for the camera to measure, and their margins are not clear cases). The candidate
# list below repeats the two GO soils four times each (a choice list's duplicates weight it):
# 8 of 18 entries GO, so about 44 % of the patches are GO (this seed draws 51 of 120, 42 %;
# 13 of the 80 neighbouring pairs draw the same soil: no seam there, the metrics skip them).
# Every generated scenario is validated before any run (the loads carried, sinkage <= 0.6 R at
# the scheduled slips, the camera sees the wheel).
#
# Budget (measured: 10 s simulated took 46-52 s per run, real-time factor 0.23-0.25, on a 2-core
# machine shared with other jobs): a 50 s run takes about 4 min there, so the 40 runs take about
# 80 min on 2 workers (less on idle cores).
name: closed_loop
seed: 4242
scenario: ../scenarios/default.yaml
rover: probe_rover
overrides:
  drive.duration_s: 50.0      # with the speeds below the probe ends 0.25-0.65 m into the third patch
  drive.prior: default        # the soils span sand to clayey soil (phi 13-38 deg, c 0-6 kPa): the broad class prior
image:
  noise_std_dn: 0.0
  gain: 1.0
sweep:
  mode: random
  runs: 40
  axes:
    soil_bin.patches.0.soil: &soils [hit_lss1_ding2015, hit_lss1_ding2015, hit_lss1_ding2015, hit_lss1_ding2015,
                                     wong2008_north_gower_clayey_loam, wong2008_north_gower_clayey_loam,
                                     wong2008_north_gower_clayey_loam, wong2008_north_gower_clayey_loam,
                                     azimi2013_sand, dlr_mars_simulant, lunar_nominal_ding2015, mars_simulant_zhou2023,
                                     shibly2005_clayey_soil, shibly2005_dry_sand, shibly2005_sandy_loam,
                                     wong2008_grenville_loam, wong2008_upland_sandy_loam, wong_reece1967_loose_sand]
    soil_bin.patches.1.soil: *soils
    soil_bin.patches.2.soil: *soils
    camera.elevation_deg: {uniform: [15.0, 35.0]}
    camera.azimuth_deg: {uniform: [-10.0, 10.0]}
    camera.distance_m: {uniform: [0.25, 0.40]}
    camera.roll_deg: {uniform: [-3.0, 3.0]}
    drive.normal_load_n: {uniform: [30.0, 60.0]}        # the start load (the setpoint takes over)
    drive.carriage_speed_m_s: {uniform: [0.025, 0.033]}
    # the slip schedule's seven points ([t_s, slip], times as the default scenario's)
    drive.slip_schedule.0.1: {uniform: [0.05, 0.40]}
    drive.slip_schedule.1.1: {uniform: [0.05, 0.40]}
    drive.slip_schedule.2.1: {uniform: [0.05, 0.40]}
    drive.slip_schedule.3.1: {uniform: [0.05, 0.40]}
    drive.slip_schedule.4.1: {uniform: [0.05, 0.40]}
    drive.slip_schedule.5.1: {uniform: [0.05, 0.40]}
    drive.slip_schedule.6.1: {uniform: [0.05, 0.40]}
