# An 8-LED arc (radius 150 mm): four LEDs on each side of the sample at elevations 15-75
# degrees, all on gpiochip0 lines 17-24. The lights lie close to one plane, so this rig
# suits texture/relief capture more than full photometric stereo.
format: photorig.rig/1
name: arc-8
camera:
  device: /dev/video0
  width: 640
  height: 480
  pixel_format: GREY
  fps: 15
  exposure_us: 8000
  gain: 1.0
  white_balance: {auto: false, red_gain: 1.0, blue_gain: 1.0}
  intrinsics_guess:
    fx: 1000
    fy: 1000
    cx: 319.5
    cy: 239.5
    distortion: [-0.05, 0.01, 0, 0, 0]
  mount:
    position_mm: [6, -10, 250]   # slightly oblique
    look_at_mm: [0, 0, 0]
    up: [0, 1, 0]                # rig +y appears toward the top of the image

leds:
  - {id: 0, chip: gpiochip0, line: 17, position_mm: [144.9, 12.0, 38.8]}
  - {id: 1, chip: gpiochip0, line: 18, position_mm: [122.9, 12.0, 86.0]}
  - {id: 2, chip: gpiochip0, line: 19, position_mm: [86.0, 12.0, 122.9]}
  - {id: 3, chip: gpiochip0, line: 20, position_mm: [38.8, 12.0, 144.9]}
  - {id: 4, chip: gpiochip0, line: 21, position_mm: [-144.9, -12.0, 38.8]}
  - {id: 5, chip: gpiochip0, line: 22, position_mm: [-122.9, -12.0, 86.0]}
  - {id: 6, chip: gpiochip0, line: 23, position_mm: [-86.0, -12.0, 122.9]}
  - {id: 7, chip: gpiochip0, line: 24, position_mm: [-38.8, -12.0, 144.9]}

sequence:
  settle_frames: 2
  settle_ms: 0
  frames_per_state: 1
  dark_frames: 1

targets:
  apriltag_board:
    family: tag36h11
    tag_size_mm: 8        # black square edge
    rows: 7
    cols: 9
    spacing_mm: 2.5       # gap between black squares (>= tag_size_mm / 4)
    first_id: 0
    centre_mm: [0, 0]
    skip_under_sample: true   # the cells under the sample stay empty: a ring of tags
  mirror_spheres:           # 25 mm chrome balls on the plane, either side of the board
    - {radius_mm: 12.5, centre_mm: [-58, 0, 12.5]}
    - {radius_mm: 12.5, centre_mm: [58, 0, 12.5]}

sample:
  centre_mm: [0, 0]
  size_mm: [40, 40]
