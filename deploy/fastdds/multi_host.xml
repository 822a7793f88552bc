<?xml version="1.0" encoding="UTF-8" ?>
<!-- Nodes on several machines: UDP with large socket buffers and a Discovery Server instead of
     multicast discovery. Start the server on one host first:
         fastdds discovery -i 0 -l <server-ip> -p 11811
     then replace 127.0.0.1 below with <server-ip> on every host (or set
     ROS_DISCOVERY_SERVER=<server-ip>:11811 and use one_host.xml). Shared memory still carries
     samples between nodes that share a host. -->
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
            <discoveryProtocol>CLIENT</discoveryProtocol>
            <discoveryServersList>
              <!-- the prefix of `fastdds discovery -i 0` -->
              <RemoteServer prefix="44.53.00.5f.45.50.52.4f.53.49.4d.41">
                <metatrafficUnicastLocatorList>
                  <locator>
                    <udpv4>
                      <address>127.0.0.1</address>
                      <port>11811</port>
                    </udpv4>
                  </locator>
                </metatrafficUnicastLocatorList>
              </RemoteServer>
            </discoveryServersList>
            <leaseDuration><sec>4</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
