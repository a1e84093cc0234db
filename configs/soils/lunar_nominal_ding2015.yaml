description: "Lunar nominal soil (Apollo-era values, as cited by Ding et al. 2015)"
citation: "Ding et al. (2015), as listed in the project reference soils.md (lunar and Mars-like soils)"
form: "bekker"
category: "sand"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 1.0
kc: 1.4
kphi: 820
c: 0.17
phi: 35
K: 0.018
K_source: "published"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
