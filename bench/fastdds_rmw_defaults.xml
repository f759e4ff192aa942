<?xml version="1.0" encoding="UTF-8" ?>
<!-- No profile: with this file as FASTDDS_DEFAULT_PROFILES_FILE the graph keeps rmw_fastrtps's
     own transports (shared memory and UDPv4), as before resonant_ctrl/graph/transport.py. -->
<dds xmlns="http://www.eprosima.com">
  <profiles/>
</dds>
