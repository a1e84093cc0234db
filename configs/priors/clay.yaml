description: "Clays and clayey soils: the clay sets of Wong (2008) and Shibly et al. (2005)"
citation: "Wong, J. Y. (2008), Theory of Ground Vehicles, 4th ed., Wiley, Table 2.3 (Bekker values: clayey soil Thailand 38 % and 55 %, heavy clay and lean clay WES, North Gower clayey loam); Shibly, Iagnemma and Dubowsky (2005), J. Terramechanics 42(1) (clayey soil, with K); as transcribed in the project reference soils.md"
derivation: "Envelope of the member sets (configs/soils), per parameter in estimation coordinates: centre = middle of the members' range, std = half the range / 1.9 (every member within 1.9 sigma), never below the floor. k_eq: the Bekker centre ln(kc / b + kphi) at the probe width b, with kc and kphi chosen so that the largest distance of a member's ln k_eq over b/2, b and 2b from the centre is smallest (minimax), std = that distance / 1.9, floor 0.5. Floors: n 0.14, phi 3 deg, c1 and c2 0.2 (the 1-sigma scales of a published Wong-Reece uncertainty propagation, soils.md), ln K 0.5 (factor 1.65; K is a default in most sets), n1 0.25 (from a centre of 0 the one published slip-sinkage value in the library, n1 = 0.5 of Zhou et al. 2023, is 2 sigma away; the other sources fit n at one slip and give no n1). Cohesion: the same rule on the estimator's coordinate u = asinh(c / 200 Pa) (terramech/coordinates.py: linear below 200 Pa, logarithmic above), the file giving the centre as its median c = 200 Pa sinh(u centre) and the 1-sigma on u as asinh_std, floor 0.5 on u (soils.md's 0.4 kPa at a sand's 0.8 kPa)."
members: [shibly2005_clayey_soil, wong2008_clayey_soil_thailand_38, wong2008_clayey_soil_thailand_55, wong2008_heavy_clay_wes, wong2008_lean_clay_wes, wong2008_north_gower_clayey_loam]
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
# member envelope: ln k_eq 13.6 to 15.2 over b/2..2b, n 0.13 to 0.73, c 2.1 to 69 kPa (the WES clays'
# 68.95 kPa against 2 to 6 kPa for the others: c is broad here), phi 10 to 34 deg, K 10 mm, c1 0.43, c2 0.32, n1 0
k_eq: {kc: 22.7, kphi: 1315.0, ln_std: 0.5}
n: {mean: 0.43, std: 0.16}
# c on u = asinh(c / 200 Pa): u 3.03 (2.07 kPa) to 6.54 (68.95 kPa)
c: {median: 12.0, asinh_std: 0.93}
phi: {mean: 22.0, std: 6.4}
K: {mean: 0.010, ln_std: 0.5}
c1: {mean: 0.43, std: 0.2}
c2: {mean: 0.32, std: 0.2}
n1: {mean: 0.0, std: 0.25}
