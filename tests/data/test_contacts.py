import numpy as np
import torch

from dexgys.data.contacts import ContactInfo, contact_info
from dexgys.hands import load_hand
from dexgys.objects import make_object


def test_fingertip_on_a_part_touches_it():
    hand = load_hand("shadow", dtype=torch.float64)
    mug = make_object("mug", seed=0)
    pts, nrm, parts = mug.sample_points(2048, seed=1)
    handle = mug.part_names.index("handle")
    i = int(np.nonzero(parts == handle)[0][0])
    pose = hand.open_pose()
    anchors = hand.contact_anchors(pose)[0].numpy()
    tip = [
        k for k, (f, s) in enumerate(zip(hand.anchor_fingers, hand.anchor_segments)) if f == "index" and s == "distal"
    ][0]
    # Move the whole hand so that one index-fingertip anchor sits 2 mm off the handle surface.
    pose[0, :3] = torch.tensor(pts[i] + 0.002 * nrm[i] - anchors[tip])
    info = contact_info(hand, pose, mug)[0]
    assert info.fingers["index"] == "handle"
    assert set(info.fingers) == set(hand.finger_names)
    far = pose.clone()
    far[0, :3] += torch.tensor([0.0, 0.0, 1.0])
    assert all(p is None for p in contact_info(hand, far, mug)[0].fingers.values())


def test_by_part_groups_in_finger_order():
    info = ContactInfo({"thumb": "body", "index": "trigger", "middle": "body", "ring": None, "little": "body"})
    assert info.by_part() == {"body": ["thumb", "middle", "little"], "trigger": ["index"]}
    assert info.touching() == {"thumb": "body", "index": "trigger", "middle": "body", "little": "body"}
