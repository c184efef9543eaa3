"""Hand kinematic models: built-in Barrett BH8-280 and iCub right hand."""

from graspdb.hands.model import CollisionSphere, Contact, HandModel, Joint, Mimic
from graspdb.hands.registry import BUILTIN_HANDS, load_hand

__all__ = ["BUILTIN_HANDS", "CollisionSphere", "Contact", "HandModel", "Joint", "Mimic",
           "load_hand"]
