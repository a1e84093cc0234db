description: "Dry sand (Land Locomotion Lab), 0 % moisture"
citation: "Wong, J. Y. (2008), Theory of Ground Vehicles, 4th ed., Wiley: table of Bekker soil values, as transcribed in several public codes (project reference soils.md)"
form: "bekker"
category: "sand"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 1.1
kc: 0.99
kphi: 1528.43
c: 1.04
phi: 28
K: 0.025
K_source: "default: not in the source table; 0.025 m is Shibly et al. 2005's value for dry sand and sandy loam (soils.md: 0.01 to 0.025 m common for sands)"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
moisture_percent: 0
