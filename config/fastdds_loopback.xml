<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for hmmapf_ros on one machine (FASTRTPS_DEFAULT_PROFILES_FILE; scripts/env.sh
  sets it). With the default transports, best-effort messages larger than ~512 KiB (a 640x480
  rgb8 image is 900 KiB) are mostly lost. A 16 MiB shared-memory segment carries them; UDPv4 is
  kept on the loopback interface only, for discovery and for peers that cannot use SHM.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>hmmapf_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>hmmapf_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="hmmapf_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>hmmapf_shm</transport_id>
        <transport_id>hmmapf_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
