description: "HIT-LSS1 lunar soil simulant"
citation: "Ding et al. (2015), as listed in the project reference soils.md (lunar and Mars-like soils)"
form: "bekker"
category: "sand"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 1.1
kc: 15.6
kphi: 2407.4
c: 0.25
phi: 31.9
K: 0.01
K_source: "published"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
