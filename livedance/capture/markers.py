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

__all__ = ["JOINT_MARKERS", "JOINT_SET"]
