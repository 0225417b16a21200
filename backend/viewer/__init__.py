"""The 3D viewer: the live pipeline's point cloud and the cameras in a viser scene (see
docs/viewer.md)."""

from backend.viewer.scene import RigScene
from backend.viewer.service import Viewer, ViewerStatus, start_viewer

__all__ = ["RigScene", "Viewer", "ViewerStatus", "start_viewer"]
