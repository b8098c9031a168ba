"""PointCloud2 <-> numpy, message <-> core types, bags, calibration/field/scene files."""
