# ChArUco calibration board for `wheelsink calibrate IMAGE --board THIS.yaml --out H.yaml`.
#
# Lay the printed board flat in the wheel plane (against the glass / the wheel's side face),
# take one photo with the measurement camera, and run the calibration; it writes the
# `camera: homography:` block of the measurement config.
#
# Format: one top-level `board:` mapping; every key below is a wheelsink.board.BoardSpec field.
# Unknown keys are errors. Lengths are in metres, view coordinates in wheel-plane-view pixels.
# Print the board with wheelsink.board.render_board and MEASURE the printed square: printers
# scale. Enter the measured square_m / marker_m, not the nominal ones.
board:
  squares_x: 5              # chessboard squares along board x (= view x, to the right)
  squares_y: 7              # chessboard squares along board y (= view y, downwards)
  square_m: 0.030           # side of one chessboard square, m
  marker_m: 0.022           # side of one ArUco marker, m (must be < square_m)
  dictionary: DICT_5X5_100  # OpenCV predefined dictionary; needs >= squares_x*squares_y/2 markers
  legacy_pattern: false     # true only for boards printed with OpenCV < 4.6 (squares_y even)
  # Placement in the view: where the board's outer corner (object point (0, 0), the top-left
  # corner of the first square) lands, and the view scale. Board x/y axes = view x/y axes.
  origin_view_px: [250.0, 190.0]
  view_px_per_m: 2000.0     # 0.5 mm per view pixel; a 0.08 m wheel is 160 px in radius
  # Size (width, height) of the wheel-plane view; `--view-size W H` overrides it.
  view_size_px: [800, 800]
