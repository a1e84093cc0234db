description: "Rigid test wheel of the Azimi et al. 2013 case"
citation: "Azimi et al. (2013), IEEE Transactions on Robotics 29(5) (project reference checks.md): r = 0.15 m, b = 0.10 m"
radius_mm: 150
width_mm: 100
width_source: "published"
