<?xml version="1.0" encoding="UTF-8" ?>
<!-- Tests: shared memory plus UDP on 127.0.0.1 only, built-in transports off, a 2 s lease.
     Each test picks its own domain id on the command line. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>uniwm_shm</transport_id>
        <type>SHM</type>
        <!-- 8 of the largest samples (a 4 MiB KV chunk plus header) -->
        <segment_size>34603008</segment_size>
        <maxMessageSize>4259840</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>uniwm_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="uniwm_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>uniwm_shm</transport_id>
          <transport_id>uniwm_udp_loopback</transport_id>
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
