"""The simulated world and its two renderers (satellite imagery, Navtech radar)."""

#: Version of everything the simulator renders. Bump it on any change to what it renders:
#: drive caches are keyed by it, and weights record the version they were trained on.
SIM_VERSION = "1.0.0"
