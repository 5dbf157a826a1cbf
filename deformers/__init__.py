"""Deformers: linear blend skinning, the Profile Mover, lip contact and untangle, each with its graph nodes.

Importing this package registers the node types (``JawNode``, ``SkinNode``,
``ProfileMoverNode``, ``LipContactNode``, ``UntangleNode``) so saved graphs that use them load.
"""

from .contact import LipContact, LipContactNode, lip_flags
from .profile_mover import ProfileMover, ProfileMoverNode
from .untangle import Untangle, UntangleNode
from .skin import JawDriver, JawNode, LinearBlendSkin, Skeleton, SkinNode, SkinWeights, skin, write_usdskel

__all__ = ["ProfileMover", "ProfileMoverNode", "JawDriver", "JawNode", "LinearBlendSkin", "Skeleton",
           "SkinNode", "SkinWeights", "skin", "write_usdskel", "LipContact", "LipContactNode", "lip_flags",
           "Untangle", "UntangleNode"]
