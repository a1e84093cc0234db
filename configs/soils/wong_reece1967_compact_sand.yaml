description: "Compact sand of the Wong-Reece driven rigid wheel tests"
citation: "Wong, J. Y., Reece, A. R. (1967), Prediction of rigid wheel performance based on the analysis of soil-wheel stresses, Part I: Performance of driven rigid wheels, J. Terramechanics 4(1): test soils (soils.md)"
form: "reece"
category: "sand"
units:
  k1: "psi"
  k2: "lbf/in^3"
  c: "psi"
  phi: "deg"
  K: "in"
n: 0.47
k1: 20.0
k2: 2.5
c: 0.1
phi: 33.3
K: 1.5
K_source: "published"
c1: 0.43
c2: 0.32
c1_c2_source: "published"
