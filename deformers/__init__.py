"""Deformers: linear blend skinning, the Profile Mover and lip contact, each with its graph nodes.

Importing this package registers the node types (``JawNode``, ``SkinNode``,
``ProfileMoverNode``, ``LipContactNode``) so saved graphs that use them load.
"""

from .contact import LipContact, LipContactNode, lip_flags
from .profile_mover import ProfileMover, ProfileMoverNode
from .skin import JawDriver, JawNode, LinearBlendSkin, Skeleton, SkinNode, SkinWeights, skin, write_usdskel

__all__ = ["ProfileMover", "ProfileMoverNode", "JawDriver", "JawNode", "LinearBlendSkin", "Skeleton",
           "SkinNode", "SkinWeights", "skin", "write_usdskel", "LipContact", "LipContactNode", "lip_flags"]
