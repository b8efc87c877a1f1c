"""The built-in authored move library: invariants every move must keep."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.errors import MotionError
from robodance.motion import authoring
from robodance.motion.authoring import K, MoveSpec, build_move, knee_bend_deg
from robodance.motion.kinematics import BODY
from robodance.motion.library import get_move, load_library, move_names, read_library
from robodance.motion.pose import bone_lengths, neutral_pose
from robodance.motion.skeleton import JOINT_INDEX as J
from robodance.paths import package_data
from robodance.types import Move

FEET = [J["l_ankle"], J["l_toe"], J["r_ankle"], J["r_toe"]]


@pytest.fixture(scope="module")
def library() -> tuple[Move, ...]:
    return load_library()


def test_library_size_names_energies(library):
    assert len(library) >= 30
    names = [m.name for m in library]
    assert len(set(names)) == len(names)
    assert {m.energy for m in library} == {1, 2, 3}
    for e in (1, 2, 3):
        assert sum(m.energy == e for m in library) >= 5
    tempos = [m.tempo_bpm for m in library]
    assert min(tempos) <= 85 and max(tempos) >= 130
    assert {m.n_beats for m in library} == {2, 4, 8}
    assert move_names() == tuple(names)
    assert load_library() is library  # cached


def test_every_move_has_the_right_shape_and_frame_count(library):
    for m in library:
        assert isinstance(m, Move)
        assert m.fps == 60.0
        assert 80 <= m.tempo_bpm <= 140, m.name
        assert m.n_beats in (2, 4, 8)
        assert m.positions_m.dtype == np.float32
        assert m.positions_m.shape == (round(m.n_beats * 60 / m.tempo_bpm * m.fps) + 1, 19, 3), m.name
        assert np.isfinite(m.positions_m).all(), m.name
        assert m.tags and set(m.tags) <= {"arms", "torso", "head", "knees", "weight_shift", "step"}, m.name
        # the beat grid falls on frames: beat k is frame k * fps * 60 / tempo exactly
        frames_per_beat = m.fps * 60.0 / m.tempo_bpm
        assert frames_per_beat == pytest.approx(round(frames_per_beat), abs=1e-9), m.name


def test_moves_start_and_end_in_neutral(library):
    neutral = neutral_pose()
    for m in library:
        assert np.abs(m.start_pose - neutral).max() < 1e-5, m.name
        assert np.abs(m.end_pose - neutral).max() < 1e-5, m.name


def test_bone_lengths_constant_over_every_move(library):
    ref = bone_lengths(neutral_pose()[None])[0]
    for m in library:
        bl = bone_lengths(m.positions_m)
        assert np.abs(bl - ref).max() < 2e-5, m.name


def test_feet_planted_except_small_steps(library):
    neutral = neutral_pose()
    for m in library:
        p = m.positions_m
        assert p[..., 2].min() >= -1e-5, f"{m.name}: below the floor"
        # feet never slide: ankle xy fixed
        for a in (J["l_ankle"], J["r_ankle"]):
            assert np.abs(p[:, a, :2] - neutral[a, :2]).max() < 1e-5, m.name
        lift = p[:, [J["l_ankle"], J["r_ankle"]], 2] - BODY.ankle_height_m
        toe_lift = p[:, [J["l_toe"], J["r_toe"]], 2]
        if "step" not in m.tags:
            assert lift.max() < 1e-5 and toe_lift.max() < 1e-5, f"{m.name} lifts a foot without the step tag"
        else:
            assert lift.max() <= 0.03 + 1e-6 and toe_lift.max() <= 0.045, m.name
            assert lift.max() > 0.005 or toe_lift.max() > 0.005, m.name
            # never both feet off the floor at once
            both = (lift[:, 0] > 1e-4) & (lift[:, 1] > 1e-4)
            assert not both.any(), m.name


def test_legs_and_pelvis_stay_within_a_small_robot_balance_margin(library):
    neutral = neutral_pose()
    for m in library:
        p = m.positions_m
        knee = knee_bend_deg(p.astype(np.float64))
        assert np.abs(knee - BODY.neutral_knee_bend_deg).max() <= 25.0 + 1e-3, m.name
        dy = p[:, J["pelvis"], 1] - neutral[J["pelvis"], 1]
        assert np.abs(dy).max() <= 0.04 + 1e-6, m.name
        dz = p[:, J["pelvis"], 2] - neutral[J["pelvis"], 2]
        assert -0.05 - 1e-6 <= dz.min() and dz.max() <= 0.01 + 1e-6, m.name
        # weight shift only where tagged
        if not {"weight_shift", "step"} & set(m.tags):
            assert np.abs(dy).max() < 1e-5, m.name


def test_arms_carry_the_dance(library):
    """Big arm ranges: most arm moves sweep the upper arm by >= 60 deg."""
    big = 0
    arm_moves = [m for m in library if "arms" in m.tags]
    for m in arm_moves:
        p = m.positions_m.astype(np.float64)
        sweep = 0.0
        for s in ("l", "r"):
            u = p[:, J[f"{s}_elbow"]] - p[:, J[f"{s}_shoulder"]]
            u /= np.linalg.norm(u, axis=-1, keepdims=True)
            sweep = max(sweep, np.degrees(np.arccos(np.clip(u @ u.T, -1, 1))).max())  # range over the move
        big += sweep >= 60.0
    assert len(arm_moves) >= 25
    assert big >= 0.6 * len(arm_moves)


def test_energy_ranks_by_joint_speed(library):
    def mean_speed(m):
        p = m.positions_m.astype(np.float64)
        return (np.linalg.norm(np.diff(p, axis=0), axis=-1) * m.fps).mean()

    by_e = {e: np.mean([mean_speed(m) for m in library if m.energy == e]) for e in (1, 2, 3)}
    assert by_e[1] < by_e[2] < by_e[3]


def test_accents_land_on_beats(library):
    """Eased moves stop (zero velocity) on each keyframe; their beat frames are keyframes."""
    m = get_move("clap_front")
    fpb = round(m.fps * 60 / m.tempo_bpm)
    p = m.positions_m.astype(np.float64)
    w = p[:, J["l_wrist"]]
    speed = np.zeros(len(w))
    speed[1:-1] = np.linalg.norm(w[2:] - w[:-2], axis=-1) / 2  # central difference
    for beat in (1, 2, 3):
        f = beat * fpb
        local = speed[f - fpb // 4:f + fpb // 4 + 1]
        assert speed[f] <= local.min() + 1e-4  # the hands stop on the beat (the clap)
    wrists = np.linalg.norm(p[:, J["l_wrist"]] - p[:, J["r_wrist"]], axis=-1)
    for beat in (1, 2, 3):
        assert wrists[beat * fpb] < 0.08  # hands together on the beat
        assert wrists[beat * fpb - fpb // 2] > 0.3  # apart on the off-beat


def test_get_move_and_errors():
    m = get_move("the_robot")
    assert m.name == "the_robot" and m.n_beats == 8
    with pytest.raises(MotionError, match="available"):
        get_move("moonwalk_backflip")
    with pytest.raises(ValueError):
        m.positions_m[0, 0, 0] = 1.0  # cached arrays are read-only


def test_generated_library_matches_the_committed_file_and_is_deterministic(tmp_path):
    moves = authoring.build_library()
    committed = read_library(package_data("moves.npz"))
    assert [m.name for m in moves] == [m.name for m in committed]
    for a, b in zip(moves, committed):
        assert (a.energy, a.tempo_bpm, a.n_beats, a.fps, a.tags) == (b.energy, b.tempo_bpm, b.n_beats, b.fps, b.tags)
        np.testing.assert_allclose(a.positions_m, b.positions_m, atol=1e-6)
    b1 = authoring.library_bytes(moves)
    b2 = authoring.library_bytes(authoring.build_library())
    assert b1 == b2
    out = tmp_path / "moves.npz"
    assert authoring.main([str(out)]) == 0
    assert out.read_bytes() == b1


def test_authoring_rejects_unsafe_moves():
    def spec(*keys, **kw):
        return MoveSpec(kw.pop("name", "bad"), kw.pop("energy", 2), 120.0, kw.pop("n_beats", 4), ("arms",),
                        tuple(keys), **kw)

    with pytest.raises(MotionError, match="pelvis_dy"):
        build_move(spec(K(0), K(2, pelvis_dy=0.08), K(4)))
    with pytest.raises(MotionError, match="deg/s"):
        build_move(spec(K(0), K(1.9, l_sho_roll=45), K(2, l_sho_roll=140), K(4)))
    with pytest.raises(MotionError, match="neutral"):
        build_move(spec(K(0, l_sho_roll=90), K(4)))
    with pytest.raises(MotionError, match="energy"):
        build_move(spec(K(0), K(4), energy=4))
    with pytest.raises(MotionError, match="n_beats"):
        build_move(spec(K(0), K(3), n_beats=3))
    with pytest.raises(MotionError, match="spine|wrists"):
        build_move(spec(K(0), K(2, l_sho_pitch=0, l_sho_roll=0, l_elbow=90), K(4)))
    with pytest.raises(KeyError):
        K(1, l_sho_yaw=10)


def test_read_library_reports_a_bad_file(tmp_path):
    with pytest.raises(MotionError, match="regenerate"):
        read_library(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(MotionError):
        read_library(tmp_path / "bad.npz")
    np.savez(tmp_path / "partial.npz", names=np.array(["x"]))
    with pytest.raises(MotionError, match="missing"):
        read_library(tmp_path / "partial.npz")
