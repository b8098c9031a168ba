# Sourced by the Makefile: keep DDS on loopback with a domain of our own unless the user
# says otherwise (see CONTRIBUTING.md, "DDS on a shared machine").
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-61}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
