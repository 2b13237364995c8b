<?xml version="1.0" encoding="UTF-8" ?>
<!-- Opt-in Fast DDS profile: a process that dies without saying goodbye (SIGKILL, a crash, power) is dropped
     from the ROS graph after 1 s instead of Fast DDS's default 20 s, so a plan waiting on it fails within 2 s.
     Use it for every node and client of a graph:
       export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix dexgrasp_selector)/share/dexgrasp_selector/config/fastdds_fast_liveliness.xml
     Cost: every participant announces itself four times a second; a process starved of CPU for more than 1 s
     is dropped (and rediscovered at its next announcement), so keep the default on overloaded machines. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="dexgrasp_fast_liveliness" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>1</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
