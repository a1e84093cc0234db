description: "Mars simulant sand with slip-sinkage n = n0 + n1 s"
citation: "Zhou et al. (2023), as listed in the project reference soils.md (lunar and Mars-like soils)"
form: "bekker"
category: "sand"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n0: 0.92
n1: 0.5
kc: 13.6
kphi: 2259.1
c: 0.4623
phi: 35
K: 0.015
K_source: "published"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
