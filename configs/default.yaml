# Default measurement config: the seed paper's setup (section 3-4).
# Probe wheel R = 80 mm; wheel-plane view 860 x 860 px in which the wheel is about 378 px in
# radius, so the paper's radius window 350-400 px applies. The homography is the camera of the
# built-in demo (a 1280 x 960 camera looking 20 deg obliquely at the wheel face), given as the
# paper gives it: four points in the camera frame (src_px) and where they land in the view
# (dst_px). Replace it with your own (wheelsink calibrate IMAGE --board BOARD.yaml --out H.yaml).
wheel:
  radius_m: 0.08             # R, probe wheel radius (seed paper section 3)
  travel_direction: right    # direction of travel in the wheel-plane view: the entry side
camera:
  homography:
    src_px: [[168.833, 72.063], [1110.167, 72.063], [1036.177, 887.1], [242.995, 887.1]]
    dst_px: [[0, 0], [859, 0], [859, 859], [0, 859]]
    view_size_px: [860, 860]
  # intrinsics:              # optional lens model (undistorted before the homography)
  #   camera_matrix: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
  #   dist_coeffs: [k1, k2, p1, p2, k3]
detection:
  radius_px: [350, 400]      # wheel radius search window in the view (seed paper section 2.2)
  n_rays: 192                # radial rays for the sub-pixel rim fit
  hough_scale: 0.25          # the coarse Hough search runs at quarter resolution
  column_step_px: 3          # spacing of boundary columns in the fine pass
  min_rim_support: 0.4       # share of visible rim rays that must agree with the circle
  max_rim_residual_px: 1.0   # a rim fit with a larger RMS residual is not the wheel
  min_boundary_points: 12
  max_sinkage_frac: 0.75     # deepest sinkage a cold search looks for, fraction of R
  tracking: true             # search near the last fit in streams, full search when it fails
  parallel: true             # WTB and WCP concurrently (two-stage parallel computation)
  hard_edged_raster: false   # true for cameras that draw edges as whole pixels (no anti-aliasing, as
                             # PyBullet's TinyRenderer): the 1-sigma then follows the chord's pixel staircase
  camera_on_limb: false      # true when the camera rides on the limb (the wheel stays put in the view): a
                             # circle that jumps by more than 3 % of r from the last frame's is implausible
  boundary_cue: auto         # colour | mono | auto: the wheel/soil boundary from colour, or from intensity and
                             # texture (mono cameras); auto takes mono when the frame has no colour
