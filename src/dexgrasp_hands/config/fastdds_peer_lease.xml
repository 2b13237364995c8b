<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS participant every DexGrasp node runs with (dexgrasp_hands.ros_node.run_node loads it unless
     FASTRTPS_DEFAULT_PROFILES_FILE names a profile of the user's, or DEXGRASP_PEER_LEASE=dds).
     The lease is what a node tells the others: "drop me if you hear nothing from me for 1 s". With Fast DDS's
     default (20 s) a SIGKILLed or crashed node stays in the ROS graph for about 20 s and a plan waiting on it
     noticed only then; with 1 s it is gone from every other process's graph within about 1 s.
     Any message from a node renews its lease; with nothing else to send it announces itself every 0.2 s, so
     a live node is dropped only if none of five announcements gets out (a process starved of CPU for 1 s). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="dexgrasp_peer_lease" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>1</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
