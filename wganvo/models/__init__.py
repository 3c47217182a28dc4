"""The generator and the critic with its pose head, and their exported files."""

from wganvo.models.critic import Critic, images_to_input
from wganvo.models.export import load_gan, load_generator, load_pose_model, save_gan, save_generator, save_pose_model
from wganvo.models.generator import Generator

__all__ = [
    "Critic",
    "Generator",
    "images_to_input",
    "load_gan",
    "load_generator",
    "load_pose_model",
    "save_gan",
    "save_generator",
    "save_pose_model",
]
