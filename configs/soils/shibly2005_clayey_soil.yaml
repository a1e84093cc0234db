description: "Clayey soil"
citation: "Shibly, Iagnemma and Dubowsky (2005), J. Terramechanics 42(1): rounded Wong values with K (soils.md)"
form: "bekker"
category: "clay"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 0.5
kc: 13.2
kphi: 692.2
c: 4.14
phi: 13
K: 0.01
K_source: "published"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
