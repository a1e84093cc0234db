description: "Sand of the rigid-wheel case (r 0.15 m, b 0.10 m, W 165 N); checks.md"
citation: "Azimi et al. (2013), IEEE Transactions on Robotics 29(5), Table III sand (project reference soils.md, checks.md)"
form: "reece"
category: "sand"
units:
  k1: "Pa"
  k2: "N/m^3"
  c: "Pa"
  phi: "deg"
  K: "m"
units_note: "k2 is printed as N/m^(n+2); with p = (k1 + k2 b)(z/b)^n and b in m it is N/m^3, and the number is used as printed"
n: 0.8
k1: 0
k2: 410000.0
c: 234
phi: 30
K: 0.013
K_source: "published"
c1: 0.18
c2: 0.32
c1_c2_source: "published"
