description: "Sandy loams and loams: the loam sets of Wong (2008) and Shibly et al. (2005)"
citation: "Wong, J. Y. (2008), Theory of Ground Vehicles, 4th ed., Wiley, Table 2.3 (Bekker values: sandy loam LLL 15 % and 22 %, sandy loam Michigan 11 % and 23 %, upland and Rubicon sandy loam, Grenville loam); Shibly, Iagnemma and Dubowsky (2005), J. Terramechanics 42(1) (sandy loam); as transcribed in the project reference soils.md"
derivation: "Envelope of the member sets (configs/soils), per parameter in estimation coordinates: centre = middle of the members' range, std = half the range / 1.9 (every member within 1.9 sigma), never below the floor. k_eq: the Bekker centre ln(kc / b + kphi) at the probe width b, with kc and kphi chosen so that the largest distance of a member's ln k_eq over b/2, b and 2b from the centre is smallest (minimax), std = that distance / 1.9, floor 0.5. Floors: n 0.14, phi 3 deg, c1 and c2 0.2 (the 1-sigma scales of a published Wong-Reece uncertainty propagation, soils.md), ln K 0.5 (factor 1.65; K is a default in most sets), n1 0.25 (from a centre of 0 the one published slip-sinkage value in the library, n1 = 0.5 of Zhou et al. 2023, is 2 sigma away; the other sources fit n at one slip and give no n1). Cohesion: the same rule on the estimator's coordinate u = asinh(c / 200 Pa) (terramech/coordinates.py: linear below 200 Pa, logarithmic above), the file giving the centre as its median c = 200 Pa sinh(u centre) and the 1-sigma on u as asinh_std, floor 0.5 on u (soils.md's 0.4 kPa at a sand's 0.8 kPa)."
members: [shibly2005_sandy_loam, wong2008_grenville_loam, wong2008_rubicon_sandy_loam, wong2008_sandy_loam_lll_15, wong2008_sandy_loam_lll_22, wong2008_sandy_loam_michigan_11, wong2008_sandy_loam_michigan_23, wong2008_upland_sandy_loam]
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
# member envelope: ln k_eq 11.1 to 15.6 over b/2..2b (LLL 22 % low: kphi 43 kN, n 0.2; Grenville high),
# n 0.2 to 1.1, c 1.4 to 9.7 kPa, phi 20 to 38 deg, K 25 mm (all defaults), c1 0.43, c2 0.32 (defaults), n1 0
k_eq: {kc: 0.11, kphi: 627.0, ln_std: 1.18}
n: {mean: 0.65, std: 0.24}
# c on u = asinh(c / 200 Pa): u 2.63 (1.38 kPa) to 4.57 (9.65 kPa)
c: {median: 3.66, asinh_std: 0.52}
phi: {mean: 29.0, std: 4.8}
K: {mean: 0.025, ln_std: 0.5}
c1: {mean: 0.43, std: 0.2}
c2: {mean: 0.32, std: 0.2}
n1: {mean: 0.0, std: 0.25}
