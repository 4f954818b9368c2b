<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile used by the test suite (test/conftest.py points
  FASTDDS_DEFAULT_PROFILES_FILE / FASTRTPS_DEFAULT_PROFILES_FILE at it).

  rmw_fastrtps loads this default participant profile first and then applies
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST on top (no multicast, 127.0.0.1 as
  initial peer), so the loopback-only restriction still holds.

  * initialAnnouncements: 20 shots every 50 ms (default 5 x 100 ms) so a
    participant started slightly after another still gets discovered fast.
  * leaseAnnouncement 0.5 s / leaseDuration 2 s (defaults 3 s / 20 s): a child
    process that dies without saying goodbye disappears from the graph in ~2 s
    instead of ~20 s, so "publisher gone" checks don't stall.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="mc_ros_test_fast_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>2</sec>
              <nanosec>0</nanosec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
            <initialAnnouncements>
              <count>20</count>
              <period>
                <sec>0</sec>
                <nanosec>50000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
