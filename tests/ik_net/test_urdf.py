"""URDF export, loaded by a real third-party parser (ikpy), against our forward kinematics."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ik_net.urdf import rpy_from_matrix, write_urdf

ikpy_chain = pytest.importorskip("ikpy.chain")


@pytest.mark.parametrize("which", ["arm", "strict_arm", "offset_arm"])
def test_ikpy_fk_matches_ours(which, request, tmp_path):
    arm = request.getfixturevalue(which)
    path = write_urdf(arm, tmp_path / f"{arm.name}.urdf")
    mask = [False] + [True] * arm.dof + [False]  # ikpy's origin link, our joints, the tool
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ikpy chatters about link types it guesses
        chain = ikpy_chain.Chain.from_urdf_file(str(path), base_elements=["base_link"], active_links_mask=mask)
    assert [link.name for link in chain.links[1:]] == [j.name for j in arm.joints] + ["tool_joint"]
    rng = np.random.default_rng(4)
    q = rng.uniform(arm.lower_rad, arm.upper_rad, size=(100, arm.dof))
    for qi in q:
        pose = chain.forward_kinematics(np.concatenate([[0.0], qi, [0.0]]))
        assert np.max(np.abs(pose[:3, 3] - arm.fk(qi))) < 1e-9
        assert np.max(np.abs(pose[:3, :3] - arm.fk_pose(qi)[:3, :3])) < 1e-9


def test_limits_and_structure(arm, tmp_path):
    root = ET.parse(write_urdf(arm, tmp_path / "a.urdf")).getroot()
    joints = root.findall("joint")
    assert [j.get("type") for j in joints] == ["revolute"] * 4 + ["fixed"]
    for j, ours in zip(joints, arm.joints, strict=False):
        limit = j.find("limit")
        assert float(limit.get("lower")) == ours.lower_rad
        assert float(limit.get("upper")) == ours.upper_rad
    assert {link.get("name") for link in root.findall("link")} >= {"base_link", "tool"}


def test_rpy_round_trip_including_gimbal_lock():
    def rot(r, p, y):
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        return rz @ ry @ rx

    rng = np.random.default_rng(0)
    for r, p, y in list(rng.uniform(-3, 3, size=(50, 3))) + [(0.3, np.pi / 2, 0.1), (0.2, -np.pi / 2, 1.0)]:
        m = rot(r, p, y)
        assert np.max(np.abs(rot(*rpy_from_matrix(m)) - m)) < 1e-12
