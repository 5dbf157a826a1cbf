"""Rig content: the face rig, its curvenet template, the procedural default face and
ICT-FaceKit's neutral head."""

from .default_face import default_face, default_landmarks
from .ict import Head, ict_head

__all__ = ["default_face", "default_landmarks", "Head", "ict_head"]
