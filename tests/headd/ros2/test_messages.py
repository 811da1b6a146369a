"""The ROS 2 message types headd publishes: their type hashes against ROS 2's own, and
their CDR."""

from __future__ import annotations

import pytest

from headd.ros2 import messages

# RIHS01 hashes as ROS 2 itself gives them: `ros2 topic info --verbose` ("Topic type
# hash") and the type-description files a ROS 2 Jazzy installation carries
# (share/<package>/msg/<Type>.json, "type_hashes"), copied from those outputs; not from
# rosbags. They have not changed between Iron and Kilted for these types. Image's is
# rosidl's generated C for it (sensor_msgs/msg/detail/image__description.c, the
# rosidl_type_hash_t bytes), as a ROS 2 build carries it. String's is in the key of a
# captured rmw_zenoh talker's /chatter publisher; DiagnosticArray's is `ros2 topic info -v`
# on a Jazzy install (a ROS 2 interoperability test suite, podomy/weld, records it so).
ROS2_JAZZY_HASHES = {
    "sensor_msgs/msg/JointState":
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "geometry_msgs/msg/PointStamped":
        "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "sensor_msgs/msg/CompressedImage":
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
    "sensor_msgs/msg/CameraInfo":
        "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    "sensor_msgs/msg/PointCloud2":
        "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
    "sensor_msgs/msg/Image":
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "diagnostic_msgs/msg/DiagnosticArray":
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
}


def test_every_published_type_has_a_known_hash():
    assert set(messages.PUBLISHED) == set(ROS2_JAZZY_HASHES)


@pytest.mark.parametrize("ros_type", sorted(ROS2_JAZZY_HASHES))
def test_type_hash_equals_ros2_jazzys(ros_type):
    assert messages.type_hash(ros_type) == ROS2_JAZZY_HASHES[ros_type]


def test_point_stamped_is_in_metres_with_its_frame_and_stamp():
    data = messages.point_stamped((120.0, -35.5, 1500.25), 1_700_000_000.25, "headd_cyclopean")
    assert data[:4] == b"\x00\x01\x00\x00"          # CDR, little endian
    msg = messages.decode(data, messages.POINT_STAMPED)
    assert (msg.point.x, msg.point.y, msg.point.z) == pytest.approx((0.12, -0.0355, 1.50025),
                                                                    abs=1e-12)
    assert msg.header.frame_id == "headd_cyclopean"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 250_000_000)


def test_diagnostic_array_carries_each_status_and_its_values():
    data = messages.diagnostic_array(
        [(0, "headd/sim: mode", "idle", "", {"mode": "idle"}),
         (2, "headd/sim: controller", "fault: link lost", "trc /dev/ttyS0",
          {"link_faults": "1", "port": "/dev/ttyS0"})], 1_700_000_000.5)
    msg = messages.decode(data, messages.DIAGNOSTIC_ARRAY)
    assert [(s.level, s.name, s.message, s.hardware_id) for s in msg.status] == [
        (0, "headd/sim: mode", "idle", ""),
        (2, "headd/sim: controller", "fault: link lost", "trc /dev/ttyS0")]
    assert [(v.key, v.value) for v in msg.status[1].values] == [("link_faults", "1"),
                                                                ("port", "/dev/ttyS0")]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 500_000_000)


def test_string_is_the_text():
    assert messages.decode(messages.string("<robot/>"), messages.STRING).data == "<robot/>"
