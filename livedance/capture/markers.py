"""The markers ``livedance capture`` tracks by default: a 17-marker joint set (thesis §3.1,
Fig. 3.1: about 15 colour markers at or around the joints).

Where each goes on the body is :data:`JOINT_MARKERS`; docs/capture.md shows them.  A take of
these markers is solved to the livedance skeleton by :mod:`livedance.corpus.joints` (a manifest
take with ``"markers": "joints"``).
"""

from __future__ import annotations

#: The joint-marker set: name -> where it goes on the body.
JOINT_MARKERS = {
    "HEAD": "top of the head (a marker on a cap)",
    "C7": "7th cervical vertebra (the bump at the base of the neck, at the back)",
    "LSHO": "left acromion (top of the shoulder)", "RSHO": "right acromion",
    "LELB": "left lateral epicondyle (outside of the elbow)", "RELB": "right elbow, outside",
    "LWRA": "left wrist, thumb side", "RWRA": "right wrist, thumb side",
    "LFWT": "left front of the pelvis (anterior superior iliac spine)",
    "RFWT": "right front of the pelvis",
    "SACR": "sacrum (back of the pelvis, between the two dimples)",
    "LKNE": "left lateral knee (outside of the knee joint line)", "RKNE": "right knee, outside",
    "LANK": "left lateral malleolus (outside of the ankle)", "RANK": "right ankle, outside",
    "LTOE": "left toe (top of the foot over the second metatarsal head)", "RTOE": "right toe",
}
JOINT_SET = tuple(JOINT_MARKERS)

#: Pairs of joint-set markers on one body segment, whose distance stays nearly constant through
#: a dance, with how far it may move (m): skin-mounted markers on one bone (forearm, shank,
#: foot, the pelvis triangle, head to neck) move by 1-3.5 cm against each other; across the
#: shoulder girdle (C7 to an acromion, an acromion to the elbow) by up to 5-7.5 cm (the ranges
#: in the tuning takes of bench/capture.py).  The tolerances add about 1 cm of triangulation
#: error.  (Hip and knee markers are not paired:
#: the hip's flexion moves the front of the pelvis against the knee by 10 cm and more.)
JOINT_SEGMENTS = (
    ("HEAD", "C7", 0.04),
    ("C7", "LSHO", 0.07), ("C7", "RSHO", 0.07),
    ("LSHO", "LELB", 0.08), ("RSHO", "RELB", 0.08),
    ("LELB", "LWRA", 0.045), ("RELB", "RWRA", 0.045),
    ("LFWT", "RFWT", 0.03), ("LFWT", "SACR", 0.03), ("RFWT", "SACR", 0.03),
    ("LKNE", "LANK", 0.03), ("RKNE", "RANK", 0.03),
    ("LANK", "LTOE", 0.04), ("RANK", "RTOE", 0.04),
)

__all__ = ["JOINT_MARKERS", "JOINT_SEGMENTS", "JOINT_SET"]
