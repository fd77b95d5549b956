"""Estimators that fuse RSL-Net's likelihoods with odometry and GNSS: the particle filter, the
GTSAM pose-graph smoother and their pieces (motion model, max-mixture factor, GNSS and its
bias model, map alignment). Their config defaults are the tuned presets ``rslpf.run`` runs."""

from .. import lazy_exports

_LAZY = {
    "ParticleFilter": "rslpf.estimators.filter",
    "ParticleFilterConfig": "rslpf.estimators.filter",
    "run_filter": "rslpf.estimators.filter",
    "PoseGraphSmoother": "rslpf.estimators.smoother",
    "SmootherConfig": "rslpf.estimators.smoother",
    "smooth_drive": "rslpf.estimators.smoother",
    "MotionNoise": "rslpf.estimators.motion_model",
    "GnssBias": "rslpf.estimators.gnss_bias",
    "MapAlignmentConfig": "rslpf.estimators.map_alignment",
    "OnlineMapAlignment": "rslpf.estimators.map_alignment",
}
__all__ = sorted(_LAZY)
__getattr__ = lazy_exports(__name__, _LAZY)
