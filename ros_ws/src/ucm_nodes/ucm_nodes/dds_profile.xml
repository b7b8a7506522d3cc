<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile of every ucm node (the launcher sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the user set one).
     Why: a participant that starts after another has finished its initial announcements
     (5 x 100 ms by default) is only discovered at the next periodic announcement, 3 s by
     default; that was the ~2.6 s stall before tick 0 in about half the runs. Announcing
     for 1 s at start and every 0.5 s after bounds that wait (docs/ros_graph.md, "Start"). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ucm_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><nanosec>500000000</nanosec></leaseAnnouncement>
          <leaseDuration><sec>10</sec></leaseDuration>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
