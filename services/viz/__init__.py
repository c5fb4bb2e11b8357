"""tello-viz: the fleet, live in Foxglove."""
