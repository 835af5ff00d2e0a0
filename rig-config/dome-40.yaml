# A 40-LED dome (radius 200 mm) like the common DIY RTI domes: 24 LEDs on gpiochip0
# (lines 4-27) and 16 on an I2C GPIO expander (gpiochip1, lines 0-15).
format: photorig.rig/1
name: dome-40
camera:
  device: /dev/video0
  width: 1280
  height: 960
  pixel_format: YUYV
  fps: 15
  exposure_us: 8000
  gain: 1.0
  white_balance: {auto: false, red_gain: 1.0, blue_gain: 1.0}
  intrinsics_guess:
    fx: 2000
    fy: 2000
    cx: 639.5
    cy: 479.5
    distortion: [-0.05, 0.01, 0, 0, 0]
  mount:
    position_mm: [6, -10, 250]   # slightly oblique
    look_at_mm: [0, 0, 0]
    up: [0, 1, 0]                # rig +y appears toward the top of the image

leds:
  - {id: 0, chip: gpiochip0, line: 4, position_mm: [187.9, 0.0, 68.4]}
  - {id: 1, chip: gpiochip0, line: 5, position_mm: [173.6, 71.9, 68.4]}
  - {id: 2, chip: gpiochip0, line: 6, position_mm: [132.9, 132.9, 68.4]}
  - {id: 3, chip: gpiochip0, line: 7, position_mm: [71.9, 173.6, 68.4]}
  - {id: 4, chip: gpiochip0, line: 8, position_mm: [0.0, 187.9, 68.4]}
  - {id: 5, chip: gpiochip0, line: 9, position_mm: [-71.9, 173.6, 68.4]}
  - {id: 6, chip: gpiochip0, line: 10, position_mm: [-132.9, 132.9, 68.4]}
  - {id: 7, chip: gpiochip0, line: 11, position_mm: [-173.6, 71.9, 68.4]}
  - {id: 8, chip: gpiochip0, line: 12, position_mm: [-187.9, 0.0, 68.4]}
  - {id: 9, chip: gpiochip0, line: 13, position_mm: [-173.6, -71.9, 68.4]}
  - {id: 10, chip: gpiochip0, line: 14, position_mm: [-132.9, -132.9, 68.4]}
  - {id: 11, chip: gpiochip0, line: 15, position_mm: [-71.9, -173.6, 68.4]}
  - {id: 12, chip: gpiochip0, line: 16, position_mm: [0.0, -187.9, 68.4]}
  - {id: 13, chip: gpiochip0, line: 17, position_mm: [71.9, -173.6, 68.4]}
  - {id: 14, chip: gpiochip0, line: 18, position_mm: [132.9, -132.9, 68.4]}
  - {id: 15, chip: gpiochip0, line: 19, position_mm: [173.6, -71.9, 68.4]}
  - {id: 16, chip: gpiochip0, line: 20, position_mm: [148.0, 39.7, 128.6]}
  - {id: 17, chip: gpiochip0, line: 21, position_mm: [108.3, 108.3, 128.6]}
  - {id: 18, chip: gpiochip0, line: 22, position_mm: [39.7, 148.0, 128.6]}
  - {id: 19, chip: gpiochip0, line: 23, position_mm: [-39.7, 148.0, 128.6]}
  - {id: 20, chip: gpiochip0, line: 24, position_mm: [-108.3, 108.3, 128.6]}
  - {id: 21, chip: gpiochip0, line: 25, position_mm: [-148.0, 39.7, 128.6]}
  - {id: 22, chip: gpiochip0, line: 26, position_mm: [-148.0, -39.7, 128.6]}
  - {id: 23, chip: gpiochip0, line: 27, position_mm: [-108.3, -108.3, 128.6]}
  - {id: 24, chip: gpiochip1, line: 0, position_mm: [-39.7, -148.0, 128.6]}
  - {id: 25, chip: gpiochip1, line: 1, position_mm: [39.7, -148.0, 128.6]}
  - {id: 26, chip: gpiochip1, line: 2, position_mm: [108.3, -108.3, 128.6]}
  - {id: 27, chip: gpiochip1, line: 3, position_mm: [148.0, -39.7, 128.6]}
  - {id: 28, chip: gpiochip1, line: 4, position_mm: [92.4, 38.3, 173.2]}
  - {id: 29, chip: gpiochip1, line: 5, position_mm: [38.3, 92.4, 173.2]}
  - {id: 30, chip: gpiochip1, line: 6, position_mm: [-38.3, 92.4, 173.2]}
  - {id: 31, chip: gpiochip1, line: 7, position_mm: [-92.4, 38.3, 173.2]}
  - {id: 32, chip: gpiochip1, line: 8, position_mm: [-92.4, -38.3, 173.2]}
  - {id: 33, chip: gpiochip1, line: 9, position_mm: [-38.3, -92.4, 173.2]}
  - {id: 34, chip: gpiochip1, line: 10, position_mm: [38.3, -92.4, 173.2]}
  - {id: 35, chip: gpiochip1, line: 11, position_mm: [92.4, -38.3, 173.2]}
  - {id: 36, chip: gpiochip1, line: 12, position_mm: [29.4, 29.4, 195.6]}
  - {id: 37, chip: gpiochip1, line: 13, position_mm: [-29.4, 29.4, 195.6]}
  - {id: 38, chip: gpiochip1, line: 14, position_mm: [-29.4, -29.4, 195.6]}
  - {id: 39, chip: gpiochip1, line: 15, position_mm: [29.4, -29.4, 195.6]}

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
