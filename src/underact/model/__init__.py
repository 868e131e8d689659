"""Model layer: hands (MJCF through MuJoCo), grasps, grasp files and built-in examples."""

from underact.model.grasp import Contact, ContactType, Grasp, GraspObject
from underact.model.grasp_file import GraspSet, load_grasps, save_grasps
from underact.model.hand import Actuation, Hand, HandKinematics
from underact.model.pose import Pose

__all__ = ["Actuation", "Contact", "ContactType", "Grasp", "GraspObject", "GraspSet", "Hand",
           "HandKinematics", "Pose", "load_grasps", "save_grasps"]
