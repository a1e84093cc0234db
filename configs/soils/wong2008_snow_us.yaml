description: "Snow (U.S.)"
citation: "Wong, J. Y. (2008), Theory of Ground Vehicles, 4th ed., Wiley: table of Bekker soil values, as transcribed in several public codes (project reference soils.md)"
form: "bekker"
category: "snow"
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
n: 1.6
kc: 4.37
kphi: 196.72
c: 1.03
phi: 19.7
K: 0.025
K_source: "default: not in the source table and no snow value in soils.md; 0.025 m, the upper end of the sand defaults"
c1: 0.43
c2: 0.32
c1_c2_source: "default: not given by the source; c1 = 0.43, c2 = 0.32 from Wong and Reece 1967 (compact sand fit, soils.md)"
