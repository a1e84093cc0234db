description: "Dry and moist sands (terrestrial): the sand sets of Wong (2008), Shibly et al. (2005), Wong and Reece (1967) and Azimi et al. (2013)"
citation: "Wong, J. Y. (2008), Theory of Ground Vehicles, 4th ed., Wiley, Table 2.3 (Bekker values: dry sand LLL, LETE sand); Shibly, Iagnemma and Dubowsky (2005), J. Terramechanics 42(1) (dry sand, with K); Wong and Reece (1967), J. Terramechanics 4(1) (loose and compact sand, c1 and c2); Azimi et al. (2013), IEEE T-RO 29(5), Table III (sand); all as transcribed in the project reference soils.md"
derivation: "Envelope of the member sets (configs/soils), per parameter in estimation coordinates: centre = middle of the members' range, std = half the range / 1.9 (every member within 1.9 sigma), never below the floor. k_eq: the Bekker centre ln(kc / b + kphi) at the probe width b, with kc and kphi chosen so that the largest distance of a member's ln k_eq over b/2, b and 2b from the centre is smallest (minimax), std = that distance / 1.9, floor 0.5. Floors: n 0.14, phi 3 deg, c1 and c2 0.2 (the 1-sigma scales of a published Wong-Reece uncertainty propagation, soils.md), ln K 0.5 (factor 1.65; K is a default in most sets), n1 0.25 (from a centre of 0 the one published slip-sinkage value in the library, n1 = 0.5 of Zhou et al. 2023, is 2 sigma away; the other sources fit n at one slip and give no n1). Cohesion: the same rule on the estimator's coordinate u = asinh(c / 200 Pa) (terramech/coordinates.py: linear below 200 Pa, logarithmic above), the file giving the centre as its median c = 200 Pa sinh(u centre) and the 1-sigma on u as asinh_std, floor 0.5 on u (soils.md's 0.4 kPa at a sand's 0.8 kPa); the range starts at c = 0 (u = 0): a cohesionless soil is this class's limit, and the probe cannot tell c below a few hundred Pa from 0."
members: [azimi2013_sand, shibly2005_dry_sand, wong2008_dry_sand_lll, wong2008_lete_sand, wong_reece1967_compact_sand, wong_reece1967_loose_sand]
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
# member envelope: ln k_eq 12.2 to 16.0 over b/2..2b (Azimi's Reece sand low, LETE high), n 0.47 to 1.15,
# c 0.23 to 1.3 kPa, phi 28 to 33.3 deg, K 13 to 38 mm, c1 0.18 to 0.43, c2 0.32, n1 0
k_eq: {kc: 0.13, kphi: 1340.0, ln_std: 1.01}
n: {mean: 0.81, std: 0.18}
# c on u = asinh(c / 200 Pa): u 0 (c = 0) to 2.57 (1.3 kPa)
c: {median: 0.334, asinh_std: 0.68}
phi: {mean: 30.7, std: 3.0}
K: {mean: 0.022, ln_std: 0.5}
c1: {mean: 0.31, std: 0.2}
c2: {mean: 0.32, std: 0.2}
n1: {mean: 0.0, std: 0.25}
