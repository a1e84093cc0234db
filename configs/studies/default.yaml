# Default study (wheelsink sweep configs/studies/default.yaml): how the probe's verdict on the
# first patch holds up across soils, slips and camera noise. 2 x 2 x 2 = 8 closed-loop runs of
# 15 s simulated each (the probe stays on the first patch, x = 0 to 0.45 m); about two minutes
# on 2 cores with the default 2 workers. (The load is not swept here: in the closed loop the
# limb's setpoint sets it; drive.normal_load_n is only the load the run starts settled at.)
#
# Keys (everything is validated before any run; errors name this file and the key or axis):
#   kind       closed_loop (default; this file) or streams (configs/studies/streams.yaml)
#   name       results go to out/studies/<name>/ unless --out says otherwise
#   seed       study seed: each run's scenario seed is SeedSequence(seed).spawn'ed per run index
#              (unless `seed` is itself an axis); random axes draw from it too
#   scenario   base scenario file (relative to this file) or `default`
#   rover      configs/rovers/<name>.yaml, the rover the verdicts are for
#   overrides  dotted path -> value, applied to every run (e.g. a shorter drive.duration_s)
#   image      post-render options applied to every frame: noise_std_dn (Gaussian pixel noise,
#              1-sigma in 0-255 digital numbers), gain (exposure / lighting level)
#   sweep      mode: grid (the product of the axes' value lists; `repeats: N` runs each point N
#              times with different seeds) or random (`runs: N` draws; an axis is a list (choice)
#              or {uniform | loguniform | integers: [lo, hi]} or {choice: [...]});
#              axes: dotted paths into the scenario (list items by index:
#              soil_bin.patches.0.soil) or image.<option>
#   metrics    optional list of columns or globs to keep (default: all; e.g. [p0.*, mean_abs_dz_mm])
name: default
seed: 2026
scenario: ../scenarios/default.yaml
rover: probe_rover
overrides:
  drive.duration_s: 15.0
image:
  noise_std_dn: 0.0
  gain: 1.0
sweep:
  mode: grid
  axes:
    soil_bin.patches.0.soil: [hit_lss1_ding2015, lunar_nominal_ding2015]   # GO and NO_GO for the probe rover
    drive.slip_schedule:                     # [t_s, slip] pairs, linear between
      - [[0, 0.10], [8, 0.35], [15, 0.10]]   # the default scenario's first 15 s
      - [[0, 0.30], [8, 0.55], [15, 0.30]]   # high slip
    image.noise_std_dn: [0.0, 6.0]
