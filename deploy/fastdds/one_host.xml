<?xml version="1.0" encoding="UTF-8" ?>
<!-- All nodes on one machine: shared memory sized for the largest KV sample (K/V goes through
     it; data-sharing is off in qos.xml), UDP for tools on other hosts, built-in transports off,
     a 2 s lease so a dead component is noticed quickly. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>uniwm_shm</transport_id>
        <type>SHM</type>
        <segment_size>67108864</segment_size>
        <maxMessageSize>4259840</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>uniwm_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="uniwm_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>uniwm_shm</transport_id>
          <transport_id>uniwm_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>2</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
