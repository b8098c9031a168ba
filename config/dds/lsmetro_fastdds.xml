<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_big</transport_id>
        <type>SHM</type>
        <segment_size>268435456</segment_size>
        <maxMessageSize>67108864</maxMessageSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="p" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>shm_big</transport_id></userTransports>
        <useBuiltinTransports>true</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
