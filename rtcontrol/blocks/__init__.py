"""The loop's blocks: each a numerical kernel, its settings and its
python-control factory.

- `plants`: the spring-mass-damper (1) and the modified Duffing oscillator (6)
- `sensor`, `actuator`: the instrument's faults (noise, quantisation, range,
  dropouts; the force bound)
- `gate`: the innovation gate (``y_used``, ``ok``)
- `observers`: Luenberger (3.3) and high-gain (4.3) observers
- `controllers`: the matching excitation (3.1, 4.1)
- `safety`: the safety logic and its low-pass filter (3.4)
- `pll`: the PLL + AGC baseline
- `ekf`: the extended Kalman filter baseline (filterpy)
- `modal`: the two-mass loop's hold, observer and controller, per mode
"""
