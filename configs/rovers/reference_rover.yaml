description: "Reference MER-class rover (six driven rigid wheels) for the passability model"
citation: >-
  MER class: six wheels, wheel diameter 0.25 m, rover mass about 174-185 kg (Lindemann and Voorhees
  2005, IEEE SMC, "Mars Exploration Rover mobility assembly design, test and performance");
  Opportunity's onboard slip limit 40 % (Maimone, Cheng and Matthies 2007, J. Field Robotics 24(3),
  visual odometry on MER). Values marked 'assumption' below are not from a source.
wheel_radius_m: 0.125          # MER wheel diameter 0.25 m
wheel_width_m: 0.16            # MER wheel width 0.16 m
wheel_load_n: 170.0            # assumption: design load of the most loaded wheel. The static share is
                               # 174 kg x 3.71 m/s^2 / 6 = 108 N; 170 N (about 1.6 x) covers rocker-bogie
                               # load transfer on slopes and steps.
n_wheels: 6
n_driven_wheels: 6
slip_limit: 0.4                # Opportunity's 40 % onboard slip limit
sinkage_limit_frac: 0.3        # assumption: stop at a sinkage of 0.3 R (37.5 mm)
ground_clearance_m: 0.30       # MER belly-pan clearance about 0.3 m (not binding for this wheel)
torque_limit_nm: 12.0          # assumption: about twice the level-ground torque this smooth-wheel model
                               # predicts on loose sand at 170 N; MER actuator data not used
drawbar_pull_margin_frac: 0.02 # assumption: extra drawbar pull of 0.02 W per wheel (about 1.1 deg of slope)
