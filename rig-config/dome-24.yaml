# A 24-LED dome (radius 150 mm) over a 40 x 40 mm sample: the bundled default rig,
# small enough for the tests and the demo. LEDs on a Raspberry Pi's gpiochip0, lines 4-27.
# Rig frame = sample frame: origin at the sample centre, z up toward the camera, mm.
format: photorig.rig/1
name: dome-24
camera:
  device: /dev/video0
  width: 640
  height: 480
  pixel_format: YUYV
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
  - {id: 0, chip: gpiochip0, line: 4, position_mm: [135.9, 0.0, 63.4]}
  - {id: 1, chip: gpiochip0, line: 5, position_mm: [117.7, 68.0, 63.4]}
  - {id: 2, chip: gpiochip0, line: 6, position_mm: [68.0, 117.7, 63.4]}
  - {id: 3, chip: gpiochip0, line: 7, position_mm: [0.0, 135.9, 63.4]}
  - {id: 4, chip: gpiochip0, line: 8, position_mm: [-68.0, 117.7, 63.4]}
  - {id: 5, chip: gpiochip0, line: 9, position_mm: [-117.7, 68.0, 63.4]}
  - {id: 6, chip: gpiochip0, line: 10, position_mm: [-135.9, 0.0, 63.4]}
  - {id: 7, chip: gpiochip0, line: 11, position_mm: [-117.7, -68.0, 63.4]}
  - {id: 8, chip: gpiochip0, line: 12, position_mm: [-68.0, -117.7, 63.4]}
  - {id: 9, chip: gpiochip0, line: 13, position_mm: [0.0, -135.9, 63.4]}
  - {id: 10, chip: gpiochip0, line: 14, position_mm: [68.0, -117.7, 63.4]}
  - {id: 11, chip: gpiochip0, line: 15, position_mm: [117.7, -68.0, 63.4]}
  - {id: 12, chip: gpiochip0, line: 16, position_mm: [89.1, 36.9, 114.9]}
  - {id: 13, chip: gpiochip0, line: 17, position_mm: [36.9, 89.1, 114.9]}
  - {id: 14, chip: gpiochip0, line: 18, position_mm: [-36.9, 89.1, 114.9]}
  - {id: 15, chip: gpiochip0, line: 19, position_mm: [-89.1, 36.9, 114.9]}
  - {id: 16, chip: gpiochip0, line: 20, position_mm: [-89.1, -36.9, 114.9]}
  - {id: 17, chip: gpiochip0, line: 21, position_mm: [-36.9, -89.1, 114.9]}
  - {id: 18, chip: gpiochip0, line: 22, position_mm: [36.9, -89.1, 114.9]}
  - {id: 19, chip: gpiochip0, line: 23, position_mm: [89.1, -36.9, 114.9]}
  - {id: 20, chip: gpiochip0, line: 24, position_mm: [32.8, 32.8, 142.7]}
  - {id: 21, chip: gpiochip0, line: 25, position_mm: [-32.8, 32.8, 142.7]}
  - {id: 22, chip: gpiochip0, line: 26, position_mm: [-32.8, -32.8, 142.7]}
  - {id: 23, chip: gpiochip0, line: 27, position_mm: [32.8, -32.8, 142.7]}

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
