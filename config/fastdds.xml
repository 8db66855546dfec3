<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of the space_id graph (FASTRTPS_DEFAULT_PROFILES_FILE points here; the
     demo and the tests set it). Reliable writers send a heartbeat every 10 ms instead of
     every 3 s, so keep-all writers learn soon that their readers have the samples, free
     their history, and a fast source is slowed by a slow reader, not stalled. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="space_id_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
