from simreal.workers.gait.joints import JOINTS, SERVO_IDS, N_JOINTS


def test_layout_has_twenty_servos_with_unique_ids():
    assert N_JOINTS == 20
    assert sorted(SERVO_IDS) == list(range(1, 21))


def test_right_side_is_odd_and_left_even():
    for joint in JOINTS:
        if joint.name.startswith("right_"):
            assert joint.servo_id % 2 == 1
        elif joint.name.startswith("left_"):
            assert joint.servo_id % 2 == 0
