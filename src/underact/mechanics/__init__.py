"""Pure-numpy mechanics: contact frames, friction-cone generators, grasp and hand maps."""

from underact.mechanics.assembly import ContactMaps, build_contact_maps
from underact.mechanics.cones import build_contact_generators
from underact.mechanics.frames import compute_contact_frames
from underact.mechanics.wrench import build_grasp_map, build_hand_map

__all__ = ["ContactMaps", "build_contact_generators", "build_contact_maps", "build_grasp_map",
           "build_hand_map",
           "compute_contact_frames"]
