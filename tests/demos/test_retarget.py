import numpy as np
import pytest

from dexteach.demos.hand import HandFrame, HandPose, J
from dexteach.demos.joints import JOINT_INDEX, JOINT_RANGES, SIM_JOINTS
from dexteach.demos.quat import quat_mul, rotvec_to_quat
from dexteach.demos.retarget import SignedRetargeter, ThesisRetargeter, cal_angle, make_retargeter, retarget_frame
from dexteach.demos.skeleton import NEUTRAL_PALM_QUAT, build_skeleton
from dexteach.errors import DexteachError

TILT = quat_mul(rotvec_to_quat(np.array([0.3, -0.5, 1.0])), NEUTRAL_PALM_QUAT)


def retarget(r, angles, side="right", quat=None):
    joints, palm = build_skeleton(angles, side, palm_pos=(0.1, 0.2, 0.3), palm_quat=quat)
    t, p = r.batch(joints[None], palm[None], side)
    return dict(zip(SIM_JOINTS, t[0], strict=True)), p[0], joints


def test_cal_angle_eq_a1_and_clipping():
    a, b = np.array([1.0, 0, 0]), np.zeros(3)
    assert cal_angle(a, b, np.array([0, 2.0, 0])) == pytest.approx(np.pi / 2)
    # collinear points whose cosine rounds past -1 must give pi, not NaN
    # anti-parallel vectors whose float cosine is -1.0000000000000002: clipped, so pi and not NaN
    u = np.array([-0.535669373161111, 0.36159505490948474, 1.3040000451301372])
    assert np.dot(u, -7.322015953741584 * u) / np.linalg.norm(u) ** 2 / 7.322015953741584 < -1.0
    assert cal_angle(u, np.zeros(3), -7.322015953741584 * u) == pytest.approx(np.pi)


@pytest.mark.parametrize("side", ["right", "left"])
def test_thesis_flexion_rows_on_known_skeleton(side):
    ang = {"FFJ2": 0.8, "FFJ1": 0.6, "MFJ2": 0.3, "MFJ1": 1.2, "RFJ2": 1.0, "RFJ1": 0.2, "LFJ2": 0.5, "LFJ1": 0.9,
           "THJ4": 0.4, "THJ1": -0.3, "THJ0": -0.7}
    out, palm_target, _ = retarget(ThesisRetargeter(), ang, side, TILT)
    for name, want in ang.items():  # no abduction: the bend reading recovers every flexion exactly
        assert out[name] == pytest.approx(want, abs=1e-9), name
    assert out["THJ2"] == 0.0 and out["THJ3"] == pytest.approx(1.1)
    assert np.allclose(palm_target[:3], (0.1, 0.2, 0.3))  # palm passes through unchanged


def test_thesis_abduction_rows_match_table_geometry():
    ang = {"FFJ3": 0.2, "FFJ2": 0.7, "MFJ3": -0.1, "RFJ3": 0.15, "LFJ3": 0.05}
    out, _, x = retarget(ThesisRetargeter(), ang)

    def theta(a, b, c):
        u, v = x[J[a]] - x[J[b]], x[J[c]] - x[J[b]]
        return np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v))

    want = {
        "FFJ3": theta("INDEX_INTERMEDIATE", "INDEX_PROXIMAL", "MIDDLE_PROXIMAL") - 1.71,
        "MFJ3": 1.57 - theta("MIDDLE_INTERMEDIATE", "MIDDLE_PROXIMAL", "INDEX_PROXIMAL"),
        "RFJ3": 1.3 - theta("RING_INTERMEDIATE", "RING_PROXIMAL", "MIDDLE_PROXIMAL"),
        "LFJ3": 1.3 - theta("LITTLE_INTERMEDIATE", "LITTLE_PROXIMAL", "MIDDLE_PROXIMAL"),
    }
    for name, w in want.items():
        lo, hi = JOINT_RANGES[JOINT_INDEX[name]]
        assert out[name] == pytest.approx(np.clip(w, lo, hi), abs=1e-9), name
    # FFJ2 is the 3-D angle to the metacarpal, so abduction leaks into it: arccos(cos a * cos f)
    assert out["FFJ2"] == pytest.approx(np.arccos(np.cos(0.2) * np.cos(0.7)), abs=1e-9)
    # radial abduction of the index raises FFJ3 in the table's reading
    wide, narrow = (retarget(ThesisRetargeter(), {"FFJ3": a})[0]["FFJ3"] for a in (0.3, 0.0))
    assert wide > narrow


def test_thesis_literal_reading_is_pinned_at_bounds():
    lit = ThesisRetargeter(convention="literal")
    for bend in (0.0, 0.5, 1.2):
        out = retarget(lit, {"FFJ2": bend, "FFJ1": bend, "MFJ3": 0.1})[0]
        assert out["FFJ1"] == 0.0 and out["FFJ2"] == 0.0  # arccos - pi <= 0, clipped into [0, 1.571]
        assert out["MFJ3"] == pytest.approx(0.349) and out["THJ4"] == pytest.approx(1.047)


def test_thesis_wrist_rows_from_palm_rotation():
    # rotate the palm about its back (+Y, -0.3 rad: the fingers turn right, Leap yaw +0.3) and lateral axis (0.2)
    q = quat_mul(NEUTRAL_PALM_QUAT, rotvec_to_quat(np.array([0.2, -0.3, 0.0])))
    out = retarget(ThesisRetargeter(), {}, quat=q)[0]
    assert out["WRJ1"] == pytest.approx(-0.489, abs=1e-3)  # -0.5 * 0.3 - 0.5 = -0.65, clipped to the ulnar bound
    assert out["WRJ0"] == pytest.approx(-1.5 * 0.2, abs=1e-9)
    q = quat_mul(NEUTRAL_PALM_QUAT, rotvec_to_quat(np.array([0.0, 0.2, 0.0])))  # fingers left: yaw -0.2
    assert retarget(ThesisRetargeter(), {}, quat=q)[0]["WRJ1"] == pytest.approx(-0.5 * -0.2 - 0.5, abs=1e-9)


def _turned(side: str, towards: str, angle: float) -> tuple[dict, dict]:
    """WRJ1 of the thesis / literal retargeters for a palm-down hand turned about the vertical.

    ``towards`` is "radial" (the fingers swing to the thumb's side) or "ulnar"; the thumb's side is read off the
    constructed skeleton, so the test does not assume which way the hand model is built.
    """
    joints, _ = build_skeleton({}, side)
    thumb_side = np.sign(joints[J["THUMB_TIP"], 1] - joints[J["PALM"], 1])  # +1: thumb at +y (the teacher's left)
    sign = thumb_side if towards == "radial" else -thumb_side  # about +z, a positive turn moves +x fingers to +y
    q = quat_mul(rotvec_to_quat(np.array([0.0, 0.0, sign * angle])), NEUTRAL_PALM_QUAT)
    tip0 = build_skeleton({}, side)[0][J["MIDDLE_TIP"]]
    tip = build_skeleton({}, side, palm_quat=q)[0][J["MIDDLE_TIP"]]
    assert np.sign(tip[1] - tip0[1]) == sign  # the constructed turn is what we say it is
    out = {name: retarget(make_retargeter(name), {}, side, q)[0]["WRJ1"] for name in ("thesis", "thesis-literal")}
    return out, {"points_right": sign < 0}


@pytest.mark.parametrize("side", ["right", "left"])
def test_wrj1_follows_leap_yaw_radial_and_ulnar(side):
    lo, hi = JOINT_RANGES[JOINT_INDEX["WRJ1"]]
    assert (lo, hi) == pytest.approx((-0.489, 0.14), abs=1e-3)
    for towards in ("radial", "ulnar"):
        for angle in (0.1, 0.3):
            out, how = _turned(side, towards, angle)
            yaw = angle if how["points_right"] else -angle  # Leap: positive when the hand points to the right
            assert out["thesis"] == pytest.approx(np.clip(-0.5 * yaw - 0.5, lo, hi), abs=1e-9), (towards, angle)
            assert out["thesis-literal"] == pytest.approx(np.clip(0.5 * yaw - 0.5, lo, hi), abs=1e-9)
    # right hand: a radial turn (towards the thumb) raises WRJ1 off the ulnar bound, as a right Shadow wrist does;
    # the sim's left hand is a right-hand model too, so the human left hand's ulnar turn (fingers left) raises it
    raises = "radial" if side == "right" else "ulnar"
    other = "ulnar" if raises == "radial" else "radial"
    assert _turned(side, raises, 0.3)[0]["thesis"] == pytest.approx(-0.35, abs=1e-9)
    assert _turned(side, raises, 0.3)[0]["thesis"] > _turned(side, raises, 0.1)[0]["thesis"]
    assert _turned(side, other, 0.3)[0]["thesis"] == pytest.approx(lo, abs=1e-9)
    # the literal reading does the opposite (the bug of issue 9): a right radial turn of 0.3 hits the ulnar bound
    assert _turned(side, raises, 0.3)[0]["thesis-literal"] == pytest.approx(lo, abs=1e-9)


@pytest.mark.parametrize("side", ["right", "left"])
def test_signed_recovers_random_angles(side):
    rng = np.random.default_rng(1)
    r = SignedRetargeter()
    for _ in range(20):
        ang = {}
        for pre in ("FF", "MF", "RF", "LF"):
            ang[f"{pre}J3"] = rng.uniform(-0.3, 0.3)
            ang[f"{pre}J2"] = rng.uniform(-0.2, 1.4)  # includes hyper-extension: the sign survives
            ang[f"{pre}J1"] = rng.uniform(0.0, 1.4)
        ang.update(THJ4=rng.uniform(-0.4, 1.0), THJ1=rng.uniform(-0.5, 0.5), THJ0=rng.uniform(-1.4, 0.0), THJ3=1.1)
        out = retarget(r, ang, side, TILT)[0]
        for name, want in ang.items():
            lo, hi = JOINT_RANGES[JOINT_INDEX[name]]
            assert out[name] == pytest.approx(np.clip(want, lo, hi), abs=1e-7), name
    assert retarget(r, {"LFJ4": 0.5}, side, TILT)[0]["LFJ4"] == pytest.approx(0.5, abs=1e-9)


def test_thesis_biased_at_straight_finger_under_noise_signed_not():
    joints, palm = build_skeleton({}, "right")
    rng = np.random.default_rng(0)
    n = 4000
    noisy = joints[None] + rng.normal(0, 0.002, (n, 26, 3))
    palms = np.broadcast_to(palm, (n, 7))
    # the thesis bend pi - arccos(.) is >= 0 by construction, so noise can only push it up
    bend = ThesisRetargeter().batch(noisy, palms, "right")[0][:, JOINT_INDEX["FFJ1"]]
    assert np.degrees(bend.mean()) > 2.0
    r = SignedRetargeter()
    r._clip = staticmethod(lambda x: x)  # look at the raw signed estimate
    signed = r.batch(noisy, palms, "right")[0][:, JOINT_INDEX["FFJ1"]]
    assert abs(np.degrees(signed.mean())) < 0.3 and (signed < 0).mean() > 0.3


def test_batch_shapes_and_bad_input():
    joints, palm = build_skeleton(np.zeros((5, 20)), "left")
    t, p = SignedRetargeter().batch(joints, palm, "left")
    assert t.shape == (5, 20) and p.shape == (5, 7)
    with pytest.raises(DexteachError):
        SignedRetargeter().batch(joints[:, :20], palm, "left")
    with pytest.raises(DexteachError):
        make_retargeter("nope")


def test_retarget_frame_missing_hand_is_nan_not_zero():
    joints, palm = build_skeleton({"FFJ1": 0.5}, "right")
    frame = HandFrame(0.0, HandPose("right", joints, np.ones(26, bool), palm), None)
    targets, palms, present = retarget_frame(make_retargeter("thesis"), frame)
    assert present.tolist() == [True, False]
    assert targets[0, JOINT_INDEX["FFJ1"]] == pytest.approx(0.5) and np.isnan(targets[1]).all()
