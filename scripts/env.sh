# Sourced by the Makefile: keep DDS on loopback with a domain of our own unless the user
# says otherwise (CONTRIBUTING.md, "DDS on a shared machine"; docs/security.md). Every
# process of the package also loads the loopback Fast DDS profile
# config/dds/lsmetro_fastdds.xml itself (lsmetro_ros/nodes/_dds.py), so that no socket is
# bound outside 127.0.0.0/8; LSMETRO_DDS_PROFILE=none turns that off.
# DDS-Security: LSMETRO_SECURITY=KEYSTORE (ROS_SECURITY_* for every process), refused
# where Fast DDS has no security plugins (the PyPI wheels: lsmetro security check).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-61}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
