import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from dexgys.geometry import (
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


@pytest.fixture
def rotvecs() -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    aa = torch.randn(500, 3, generator=g, dtype=torch.float64)
    aa[:5] = 0.0  # identity
    aa[5] = torch.tensor([np.pi, 0, 0])  # half turn
    return aa


def test_axis_angle_matches_scipy(rotvecs):
    ours = axis_angle_to_matrix(rotvecs).numpy()
    ref = Rotation.from_rotvec(rotvecs.numpy()).as_matrix()
    assert np.abs(ours - ref).max() < 1e-12


def test_quaternion_matches_scipy(rotvecs):
    q = matrix_to_quaternion(axis_angle_to_matrix(rotvecs)).numpy()
    ref = Rotation.from_rotvec(rotvecs.numpy()).as_quat(scalar_first=True)
    ref = np.where(ref[:, :1] < 0, -ref, ref)
    # q and -q are the same rotation; at w = 0 either sign is valid.
    err = np.minimum(np.abs(q - ref).max(1), np.abs(q + ref).max(1))
    assert err.max() < 1e-6
    assert np.allclose(
        quaternion_to_matrix(torch.tensor(q)).numpy(), Rotation.from_quat(ref, scalar_first=True).as_matrix(), atol=1e-6
    )


def test_round_trips(rotvecs):
    r = axis_angle_to_matrix(rotvecs)
    assert torch.allclose(axis_angle_to_matrix(matrix_to_axis_angle(r)), r, atol=1e-6)
    assert torch.allclose(rot6d_to_matrix(matrix_to_rot6d(r)), r, atol=1e-12)
    assert torch.allclose(quaternion_to_matrix(matrix_to_quaternion(r)), r, atol=1e-6)


@pytest.mark.parametrize("convention", ["XYZ", "ZYX", "YZX", "ZXZ", "XYX"])
def test_euler_matches_scipy_intrinsic(rotvecs, convention):
    r = axis_angle_to_matrix(rotvecs[6:])
    e = matrix_to_euler(r, convention)
    assert torch.allclose(euler_to_matrix(e, convention), r, atol=1e-9)
    ref = Rotation.from_euler(convention, e.numpy()).as_matrix()  # upper case = intrinsic in scipy
    assert np.abs(ref - r.numpy()).max() < 1e-9


def test_bad_euler_convention():
    with pytest.raises(ValueError, match="convention"):
        euler_to_matrix(torch.zeros(3), "XXY")


def test_quaternion_multiply_composes():
    a = matrix_to_quaternion(axis_angle_to_matrix(torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64)))
    b = matrix_to_quaternion(axis_angle_to_matrix(torch.tensor([-1.0, 0.4, 0.1], dtype=torch.float64)))
    ab = quaternion_to_matrix(quaternion_multiply(a, b))
    assert torch.allclose(ab, quaternion_to_matrix(a) @ quaternion_to_matrix(b), atol=1e-12)


def test_gradients_finite_at_identity():
    aa = torch.zeros(4, 3, dtype=torch.float64, requires_grad=True)
    axis_angle_to_matrix(aa).sum().backward()
    assert torch.isfinite(aa.grad).all()
    assert torch.autograd.gradcheck(axis_angle_to_matrix, (torch.randn(3, 3, dtype=torch.float64, requires_grad=True),))
    assert torch.autograd.gradcheck(rot6d_to_matrix, (torch.randn(3, 6, dtype=torch.float64, requires_grad=True),))


def test_rotation_angle_matches_scipy():
    a, b = Rotation.random(50, random_state=1), Rotation.random(50, random_state=2)
    ra, rb = (torch.tensor(r.as_matrix(), dtype=torch.float64) for r in (a, b))
    ref = (a.inv() * b).magnitude()
    assert np.allclose(rotation_angle(ra, rb).numpy(), ref, atol=1e-9)
    # Accurate at the ends, where arccos((trace - 1) / 2) loses digits.
    small = torch.tensor(Rotation.from_rotvec([[1e-7, 0, 0], [0, math.pi - 1e-7, 0]]).as_matrix())
    eye = torch.eye(3, dtype=torch.float64).expand(2, 3, 3)
    assert np.allclose(rotation_angle(eye, small).numpy(), [1e-7, math.pi - 1e-7], rtol=1e-6)
