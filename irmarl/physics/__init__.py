"""MuJoCo backend: scene building, the low-level diff-drive controller and the stepped world."""

from irmarl.physics.scene import ITEM_ASSETS, build_scene, export_scene
from irmarl.physics.world import PhysicsError, PhysicsWorld

__all__ = ["ITEM_ASSETS", "PhysicsError", "PhysicsWorld", "build_scene", "export_scene"]
