description: "Broad default: every set of the soil library (snow included), for a soil of unknown class"
citation: "All sets of configs/soils: Wong (2008) Theory of Ground Vehicles, 4th ed., Table 2.3; Shibly et al. (2005); Wong and Reece (1967); Azimi et al. (2013); Ding et al. (2015); Zhou et al. (2023); DLR Mars soil simulant; as transcribed in the project reference soils.md"
derivation: "Envelope of the member sets (configs/soils), per parameter in estimation coordinates: centre = middle of the members' range, std = half the range / 1.9 (every member within 1.9 sigma), never below the floor. k_eq: the Bekker centre ln(kc / b + kphi) at the probe width b, with kc and kphi chosen so that the largest distance of a member's ln k_eq over b/2, b and 2b from the centre is smallest (minimax), std = that distance / 1.9, floor 0.5. Floors: n 0.14, phi 3 deg, c1 and c2 0.2 (the 1-sigma scales of a published Wong-Reece uncertainty propagation, soils.md), ln K 0.5 (factor 1.65; K is a default in most sets), n1 0.25 (from a centre of 0 the one published slip-sinkage value in the library, n1 = 0.5 of Zhou et al. 2023, is 2 sigma away; the other sources fit n at one slip and give no n1). Cohesion: the same rule on the estimator's coordinate u = asinh(c / 200 Pa) (terramech/coordinates.py: linear below 200 Pa, logarithmic above), the file giving the centre as its median c = 200 Pa sinh(u centre) and the 1-sigma on u as asinh_std, floor 0.5 on u (soils.md's 0.4 kPa at a sand's 0.8 kPa); the range starts at c = 0 (u = 0): a cohesionless soil is this class's limit, and the probe cannot tell c below a few hundred Pa from 0."
members: all
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
# envelope of the whole library: ln k_eq 11.1 to 16.0 over b/2..2b, n 0.13 to 1.6 (snow), c 0.17 to 69 kPa,
# phi 10 to 38 deg, K 10 to 38 mm, c1 0.18 to 0.43, c2 0.32, n1 0 to 0.5
k_eq: {kc: 16.0, kphi: 498.0, ln_std: 1.2}
n: {mean: 0.87, std: 0.39}
# c on u = asinh(c / 200 Pa): u 0 (c = 0) to 6.54 (68.95 kPa)
c: {median: 2.62, asinh_std: 1.72}
phi: {mean: 24.0, std: 7.4}
K: {mean: 0.0195, ln_std: 0.5}
c1: {mean: 0.31, std: 0.2}
c2: {mean: 0.32, std: 0.2}
n1: {mean: 0.25, std: 0.25}
