"""Deformers: linear blend skinning and the Profile Mover, each with its graph nodes.

Importing this package registers the node types (``JawNode``, ``SkinNode``,
``ProfileMoverNode``) so saved graphs that use them load.
"""

from .profile_mover import ProfileMover, ProfileMoverNode
from .skin import JawDriver, JawNode, LinearBlendSkin, Skeleton, SkinNode, SkinWeights, skin, write_usdskel

__all__ = ["ProfileMover", "ProfileMoverNode", "JawDriver", "JawNode", "LinearBlendSkin", "Skeleton",
           "SkinNode", "SkinWeights", "skin", "write_usdskel"]

from .contact import LipContact, LipContactNode, lip_flags  # noqa: E402

__all__ += ["LipContact", "LipContactNode", "lip_flags"]
