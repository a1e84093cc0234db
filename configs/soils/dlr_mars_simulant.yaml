description: "DLR Mars soil simulant"
citation: "DLR Mars soil simulant, as listed in the project reference soils.md (lunar and Mars-like soils); K not from the source"
form: "bekker"
category: "sand"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 0.8
kc: 5.79
kphi: 180
c: 0.3
phi: 17.8
K: 0.01
K_source: "default: 0.01 m, listed in soils.md as not from the source"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
