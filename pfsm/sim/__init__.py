"""The submicroscopic model: a Khepera IV in a pymunk arena (stands in for Webots)."""

from pfsm.sim.episode import EpisodeResult, Trajectory, run_episode
from pfsm.sim.robot import KHEPERA4, Khepera4
from pfsm.sim.world import Pose, World, fixed_world, random_world

__all__ = [
    "EpisodeResult",
    "Trajectory",
    "run_episode",
    "KHEPERA4",
    "Khepera4",
    "Pose",
    "World",
    "fixed_world",
    "random_world",
]
