description: "Sandy loam"
citation: "Shibly, Iagnemma and Dubowsky (2005), J. Terramechanics 42(1): rounded Wong values with K (soils.md)"
form: "bekker"
category: "loam"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 0.7
kc: 5.3
kphi: 1515.0
c: 1.7
phi: 29
K: 0.025
K_source: "published"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
