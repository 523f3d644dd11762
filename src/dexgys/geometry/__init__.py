"""Batched, differentiable geometry: rotation conversions and rigid transforms."""

from dexgys.geometry.rotations import (
    axis_angle_to_matrix,
    euler_to_matrix,
    matrix_to_axis_angle,
    matrix_to_euler,
    matrix_to_quaternion,
    matrix_to_rot6d,
    quaternion_multiply,
    quaternion_to_matrix,
    rot6d_to_matrix,
    rotation_angle,
)

__all__ = [
    "axis_angle_to_matrix",
    "euler_to_matrix",
    "matrix_to_axis_angle",
    "matrix_to_euler",
    "matrix_to_quaternion",
    "matrix_to_rot6d",
    "quaternion_multiply",
    "quaternion_to_matrix",
    "rot6d_to_matrix",
    "rotation_angle",
]
