"""The 3D viewer: the live pipeline's point cloud and the cameras in a viser scene (see
docs/viewer.md)."""

from backend.viz.scene import RigScene
from backend.viz.service import Viewer, ViewerStatus, start_viewer

__all__ = ["RigScene", "Viewer", "ViewerStatus", "start_viewer"]
