description: "Probe wheel of the wheel-on-limb system in the seed paper"
citation: "Seed paper (seeds/000_590c216eb0e8c407.txt), section 3: actual wheel radius 80 mm (diameter 160 mm)"
radius_mm: 80
width_mm: 53.3
width_source: "default: the seed paper gives no width; 53.3 mm keeps the width-to-radius ratio b/r = 2/3 of the Azimi et al. 2013 test wheel (r 0.15 m, b 0.10 m, checks.md)"
