description: "Small rover whose wheels are the probe wheel (the simulator's default)"
citation: >-
  The seed paper's wheel-on-limb rig presses the probe wheel with the load the rover's wheel
  carries (section 3); with the rover's own wheel on the limb nothing has to be carried across
  widths. Wheel as configs/wheels/probe_wheel.yaml; every other value is an assumption for a
  rover of about 20 kg on Mars (4 x 45 N = 180 N = 48 kg x 3.71 m/s^2 would be the static share
  of a 48 kg rover; 45 N is also the probe's baseline for the reference rover).
wheel_radius_m: 0.08
wheel_width_m: 0.0533
wheel_load_n: 45.0             # assumption
n_wheels: 4
n_driven_wheels: 4
slip_limit: 0.4                # as Opportunity's onboard limit
sinkage_limit_frac: 0.3        # assumption: 24 mm
ground_clearance_m: 0.15       # assumption (not binding)
torque_limit_nm: 3.0           # assumption
drawbar_pull_margin_frac: 0.02 # assumption
