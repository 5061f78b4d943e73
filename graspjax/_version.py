"""The package version (a leaf: imported by the build stamp of checkpoints and by ``graspjax``)."""

__version__ = "0.1.0"
