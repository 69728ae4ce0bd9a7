"""Camera thumbnails on demand, over real zenoh: no subscription until a robot is watched,
thumbnails scaled down in RGB order, bad frames dropped, at most `max_rate` decoded."""

from __future__ import annotations

import time

import pytest

from control_center.cameras import CameraFeed
from shared.keys import Keys
from tests.support.frames import plain_rgbd

KEYS = Keys()


def _shown(wait_until, publisher, payload: bytes, feed: CameraFeed) -> None:
    """Send `payload` until the feed has a thumbnail (the first puts may beat the subscription)."""
    def sent_and_shown() -> bool:
        publisher.put(payload)
        return feed.latest is not None
    wait_until(sent_and_shown, what="a thumbnail")


def test_a_robots_camera_is_subscribed_only_while_watched(peer_link, wait_until):
    center, robot = peer_link
    publisher = robot.declare_publisher(KEYS.sensor("g1_0", "rgbd"))
    feed = CameraFeed(center, KEYS, width=320, max_rate=1e9)
    try:
        time.sleep(0.5)
        assert not publisher.matching_status.matching  # nobody takes the video in
        with pytest.raises(ValueError):
            feed.watch("not an id!")
        feed.watch("g1_0")
        assert feed.robot == "g1_0"
        wait_until(lambda: publisher.matching_status.matching, what="the subscription")

        _shown(wait_until, publisher, plain_rgbd("g1_0", (0, 0, 255), stamp=7.5), feed)  # red, in OpenCV's BGR
        thumb = feed.latest
        assert thumb.robot_id == "g1_0" and thumb.stamp == 7.5 and thumb.rgb.shape == (240, 320, 3)
        assert thumb.rgb[120, 160, 0] > 200 and thumb.rgb[120, 160, 2] < 50  # shown as RGB

        feed.watch(None)
        assert feed.latest is None
        wait_until(lambda: not publisher.matching_status.matching, what="the subscription gone")
    finally:
        feed.close()
        publisher.undeclare()


def test_bad_frames_are_dropped_and_the_rate_is_capped_before_decoding(peer_link, wait_until):
    center, robot = peer_link
    publisher = robot.declare_publisher(KEYS.sensor("g1_0", "rgbd"))
    feed = CameraFeed(center, KEYS, max_rate=1e9)
    try:
        feed.watch("g1_0")
        wait_until(lambda: publisher.matching_status.matching, what="the subscription")
        publisher.put(plain_rgbd("g1_1", (0, 0, 255)))  # another robot's id on g1_0's key
        publisher.put(plain_rgbd("g1_0", (0, 0, 255), jpeg=b"not a jpeg"))
        publisher.put(b"\x93not msgpack")
        wait_until(lambda: feed.drops.count == 3, what="three drops")
        assert feed.latest is None

        slow = CameraFeed(center, KEYS, max_rate=1e-6)  # one frame, then none for 11 days
        slow.watch("g1_0")
        try:
            wait_until(lambda: publisher.matching_status.matching, what="the subscription")
            _shown(wait_until, publisher, plain_rgbd("g1_0", (255, 0, 0), stamp=1.0), slow)
            for k in range(5):
                publisher.put(plain_rgbd("g1_0", (0, 255, 0), stamp=2.0 + k))
            wait_until(lambda: feed.latest is not None and feed.latest.stamp >= 6.0, what="the later frames")
            assert slow.latest.stamp == 1.0 and slow.drops.count == 0
        finally:
            slow.close()
    finally:
        feed.close()
        publisher.undeclare()
