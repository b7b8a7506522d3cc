<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profiles of every ucm process (ucm_nodes.dds sets FASTRTPS_DEFAULT_PROFILES_FILE
     to this file unless the user set one; docs/ros_graph.md, "Start", "Recorder throughput").
     Participant: a participant that starts after another has finished its initial
     announcements (5 x 100 ms by default) is only discovered at the next periodic
     announcement, 3 s by default; that was the 1.3-2.8 s stall before tick 0 in about half
     the runs. Announcing 20 x 50 ms at start and every 0.5 s after bounds that wait.
     Writers: a reliable writer repairs a sample its reader missed (e.g. a full shared-memory
     queue) after its next heartbeat, 3 s by default; a keep-last writer that publishes more
     than its depth in that time has dropped the sample, so the reader lost it (seen at
     ~10k msg/s on the wrench topic, 2 samples per tick). Heartbeat every 100 ms.
     No heartbeat piggybacked on the data: a writer whose history is full (every transient
     local writer of a lockstep run once it has sent `history_depth` samples: it keeps what
     was acknowledged) sent one with every sample, so every reader answered every sample
     with an ACKNACK through its event thread; the periodic heartbeat above is what repairs a
     lost sample in lockstep anyway (no next sample comes before the repair). NACKs are
     suppressed 10 ms after a send (default 0): the suppression timer of each reader of a
     sample woke the writer's event thread once per sample. docs/ros_graph.md "Cost per tick".
     No transport and no interface list: the file serves localhost and subnet discovery. -->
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
  <data_writer profile_name="ucm_writer" is_default_profile="true">
    <qos>
      <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
    </qos>
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      <nackSupressionDuration><sec>0</sec><nanosec>10000000</nanosec></nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
