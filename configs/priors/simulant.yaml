description: "Lunar and Mars regolith and their simulants (low cohesion, low kc, slip-sinkage where measured)"
citation: "Ding et al. (2015) (lunar nominal soil, Apollo-era values; HIT-LSS1 lunar simulant); Zhou et al. (2023) (Mars simulant sand, slip-sinkage n = n0 + n1 s, n1 = 0.5); DLR Mars soil simulant; as transcribed in the project reference soils.md"
derivation: "Envelope of the member sets (configs/soils), per parameter in estimation coordinates: centre = middle of the members' range, std = half the range / 1.9 (every member within 1.9 sigma), never below the floor. k_eq: the Bekker centre ln(kc / b + kphi) at the probe width b, with kc and kphi chosen so that the largest distance of a member's ln k_eq over b/2, b and 2b from the centre is smallest (minimax), std = that distance / 1.9, floor 0.5. Floors: n 0.14, phi 3 deg, c1 and c2 0.2 (the 1-sigma scales of a published Wong-Reece uncertainty propagation, soils.md), ln K 0.5 (factor 1.65; K is a default in most sets), n1 0.25 (from a centre of 0 the one published slip-sinkage value in the library, n1 = 0.5 of Zhou et al. 2023, is 2 sigma away; the other sources fit n at one slip and give no n1). Cohesion: the same rule on the estimator's coordinate u = asinh(c / 200 Pa) (terramech/coordinates.py: linear below 200 Pa, logarithmic above), the file giving the centre as its median c = 200 Pa sinh(u centre) and the 1-sigma on u as asinh_std, floor 0.5 on u (soils.md's 0.4 kPa at a sand's 0.8 kPa); the range starts at c = 0 (u = 0): a cohesionless soil is this class's limit, and the probe cannot tell c below a few hundred Pa from 0."
members: [dlr_mars_simulant, hit_lss1_ding2015, lunar_nominal_ding2015, mars_simulant_zhou2023]
units:
  kc: "kN/m^(n+1)"
  kphi: "kN/m^(n+2)"
  c: "kPa"
  phi: "deg"
  K: "m"
# member envelope: ln k_eq 12.4 to 14.9 over b/2..2b (DLR low: kphi 180 kN), n 0.8 to 1.1, c 0.17 to 0.46 kPa,
# phi 17.8 to 35 deg (DLR low), K 10 to 18 mm, c1 0.43, c2 0.32 (defaults), n1 0 to 0.5
k_eq: {kc: 9.9, kphi: 681.0, ln_std: 0.63}
n: {mean: 0.95, std: 0.14}
# c on u = asinh(c / 200 Pa): u 0 (c = 0) to 1.58 (0.46 kPa); half-range/1.9 = 0.41, the floor holds
c: {median: 0.174, asinh_std: 0.5}
phi: {mean: 26.4, std: 4.6}
K: {mean: 0.0134, ln_std: 0.5}
c1: {mean: 0.43, std: 0.2}
c2: {mean: 0.32, std: 0.2}
n1: {mean: 0.25, std: 0.25}
