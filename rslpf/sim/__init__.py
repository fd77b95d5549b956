"""The simulated world and its two renderers (satellite imagery, Navtech radar)."""

#: Version of everything the simulator renders. Bump it on any change to what it renders:
#: drive caches are keyed by it, and weights record the version they were trained on.
SIM_VERSION = "1.3.0"
# 1.1.0: the satellite image's georeferencing rotation is capped at 8 m of displacement
#        (rslpf.sim.satellite); worlds up to ~2.2 km across render exactly as in 1.0.0.
# 1.1.1: a scan no longer depends on the scans cast before it in the same process (the raster
#        window's origin changed float32 rounding of the sampling positions, and a reused window
#        could be sampled next to its edge): a few pixels of some 1.1.0 scans differ.
# 1.2.0: the radar samples its rays every 4 range bins (2 before), with opaque structure
#        returning what 2 bins of it intercept, and takes each scan's speckle from a bank of 8
#        fields at a random circular shift: 0.43 of 1.1.1's time a scan, the same statistics
#        within the checks of benchmarks/sim_speed.py. The imagery renders as in 1.1.1.
# 1.3.0: the radar calibrated on the real Oxford scans' statistics (benchmarks/radar_calibration.py,
#        docs/sim_vs_real.md): 1 dB more gain, returns falling as r^-0.2 (r^-0.4), saturation
#        streaks strong enough to light their azimuth; urban drives among 20 moving vehicles per
#        km of road (6), the real street's world among the same traffic. The imagery renders as
#        in 1.1.1.
