"""Rig content: the face rig, its curvenet template and the procedural default face."""

from .default_face import default_face, default_landmarks

__all__ = ["default_face", "default_landmarks"]
