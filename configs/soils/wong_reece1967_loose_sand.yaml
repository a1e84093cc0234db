description: "Loose sand of the Wong-Reece driven rigid wheel tests"
citation: "Wong, J. Y., Reece, A. R. (1967), Prediction of rigid wheel performance based on the analysis of soil-wheel stresses, Part I: Performance of driven rigid wheels, J. Terramechanics 4(1): test soils (soils.md)"
form: "reece"
category: "sand"
units:
  k1: "psi"
  k2: "lbf/in^3"
  c: "psi"
  phi: "deg"
  K: "in"
n: 1.15
k1: 0
k2: 2.0
c: 0.12
phi: 31.1
K: 1.5
K_source: "published"
c1: 0.18
c2: 0.32
c1_c2_source: "published"
