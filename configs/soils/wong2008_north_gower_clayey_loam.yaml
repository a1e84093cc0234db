description: "North Gower clayey loam, 46 % moisture"
citation: "Wong, J. Y. (2008), Theory of Ground Vehicles, 4th ed., Wiley: table of Bekker soil values, as transcribed in several public codes (project reference soils.md)"
form: "bekker"
category: "clay"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 0.73
kc: 41.6
kphi: 2471
c: 6.1
phi: 26.6
K: 0.01
K_source: "default: not in the source table; 0.01 m is Shibly et al. 2005's value for clayey soil"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
moisture_percent: 46
