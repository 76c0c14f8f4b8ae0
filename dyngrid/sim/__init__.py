"""World simulator: static geometry, scheduled semi-static objects, dynamic objects, laser and odometry."""
