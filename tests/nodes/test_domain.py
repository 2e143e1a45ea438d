"""In-process nodes run in the test's own ROS domain (conftest's ros_domain fixture)."""

from __future__ import annotations


def test_harness_context_uses_the_test_domain(ros, ros_domain):
    assert ros.context.get_domain_id() == ros_domain
